"""Package data: the bundled road networks (``networks/<road>/``: plain XML sources, the
built ``.net.xml``, scenario TOMLs), the demo batch (``demo.toml``) and the bundled DQN
checkpoints (``checkpoints/``). No code: :mod:`lanesim.core.bundled` finds them.
"""
