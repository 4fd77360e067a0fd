"""Where the bundled files live (:mod:`lanesim.data`), and finding a network or a
scenario by name.

:func:`bundled_net_path` maps a bundled road's name to its ``.net.xml`` (what a
scenario's ``[network] name`` needs); :func:`resolve_net` also accepts a path or
a folder holding one network, as the ``lanesim net`` commands do.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from lanesim.core.errors import LanesimError


def data_root() -> Path:
    """The :mod:`lanesim.data` folder: ``networks/``, ``checkpoints/``, ``demo.toml``."""
    return Path(str(resources.files("lanesim.data")))


def networks_root() -> Path:
    """``lanesim/data/networks``: one folder per bundled road."""
    return data_root() / "networks"


def checkpoint_path(name: str) -> Path:
    """A bundled checkpoint file, ``lanesim/data/checkpoints/<name>``."""
    return data_root() / "checkpoints" / name


def demo_spec_path() -> Path:
    """The batch spec ``lanesim demo`` runs."""
    return data_root() / "demo.toml"


def bundled_names() -> list[str]:
    """Names of the bundled roads (folders ``lanesim/data/networks/NAME/NAME.net.xml``)."""
    root = networks_root()
    return sorted(p.name for p in root.iterdir()
                  if p.is_dir() and (p / f"{p.name}.net.xml").is_file())


def bundled_net_path(name: str) -> Path:
    """``lanesim/data/networks/<name>/<name>.net.xml``; a LanesimError lists the names if
    unknown."""
    names = bundled_names()
    if name not in names:
        raise LanesimError(name, "no bundled road by that name",
                           f"bundled roads: {', '.join(names) or 'none'}")
    return networks_root() / name / f"{name}.net.xml"


def resolve_net(name_or_path: str | Path) -> Path:
    """A ``.net.xml`` named by path, by a folder holding one, or by a bundled road's name."""
    path = Path(name_or_path)
    if path.is_dir():
        nets = sorted(path.glob("*.net.xml"))
        if len(nets) != 1:
            found = "none" if not nets else ", ".join(p.name for p in nets)
            raise LanesimError(path, f"expected one *.net.xml in the folder, found {found}",
                               "name the file, or build one with 'lanesim net build'")
        return nets[0]
    if path.exists() or path.suffix == ".xml" or os.sep in str(name_or_path):
        if not path.is_file():
            raise LanesimError(path, "no such file", "check the path")
        return path
    return bundled_net_path(str(name_or_path))


def bundled_scenarios() -> list[str]:
    """Names of every bundled scenario, e.g. ['highway3/dense', 'highway3/light', ...]."""
    root = networks_root()
    names = []
    for road in sorted(p for p in root.iterdir() if p.is_dir()):
        for file in sorted(road.iterdir()):
            if file.name.endswith(".toml"):
                names.append(f"{road.name}/{file.name.removesuffix('.toml')}")
    return names


def resolve_scenario_path(name_or_path: str | Path) -> tuple[str, Path]:
    """A bundled name ('highway3/dense') or a file path → (display name, file).

    A file's display name — the ``scenario`` column of its rows — is its stem, however
    the path is spelt, so ``run`` and ``batch`` label the same file alike.
    """
    text = str(name_or_path)
    path = Path(text)
    if path.suffix == ".toml" or path.exists():
        return path.stem, path
    parts = text.split("/")
    if len(parts) == 2:
        candidate = networks_root() / parts[0] / f"{parts[1]}.toml"
        if candidate.is_file():
            return text, candidate
    raise LanesimError(text, "no such scenario",
                       f"give a .toml file or one of: {', '.join(bundled_scenarios())}")
