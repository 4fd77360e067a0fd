"""The base every layer stands on: errors, typed config, scenarios, atomic writes, seeds.

Nothing here imports another lanesim layer, SUMO or torch: :mod:`~lanesim.core.errors`
(the one-line :class:`~lanesim.core.errors.LanesimError`), :mod:`~lanesim.core.config`
(``option()`` fields and their rules), :mod:`~lanesim.core.scenario` (scenario TOML →
validated dataclasses), :mod:`~lanesim.core.bundled` (the roads shipped in
:mod:`lanesim.data`), :mod:`~lanesim.core.atomic` (the one atomic-write helper) and
:mod:`~lanesim.core.seeds` (episode → SUMO seed).
"""
