"""The roads shipped in the ``sumo_nets`` data package, and finding a network by name.

:func:`bundled_net_path` maps a bundled road's name to its ``.net.xml`` (what a
scenario's ``[network] name`` needs); :func:`resolve_net` also accepts a path or
a folder holding one network, as the ``lanesim net`` commands do.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from lanesim.errors import LanesimError


def _bundled_root() -> Path:
    return Path(str(resources.files("sumo_nets")))


def bundled_names() -> list[str]:
    """Names of the roads shipped in ``sumo_nets`` (folders holding ``NAME/NAME.net.xml``)."""
    root = _bundled_root()
    return sorted(p.name for p in root.iterdir()
                  if p.is_dir() and (p / f"{p.name}.net.xml").is_file())


def bundled_net_path(name: str) -> Path:
    """``sumo_nets/<name>/<name>.net.xml``; a LanesimError lists the names if unknown."""
    names = bundled_names()
    if name not in names:
        raise LanesimError(name, "no bundled road by that name",
                           f"bundled roads: {', '.join(names) or 'none'}")
    return _bundled_root() / name / f"{name}.net.xml"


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
