"""SUMO's command-line tools (sumo, sumo-gui, netconvert, netedit, duarouter).

They come from the pinned ``eclipse-sumo`` wheel through ``sumolib.checkBinary``;
``SUMO_HOME`` is not required. Running one returns its output or raises a
:class:`~lanesim.core.errors.SumoError` carrying the tool's own message.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import sumolib

from lanesim.core.errors import SumoError


def binary(name: str) -> str:
    """Absolute path of a SUMO tool, preferring the pinned wheel's copy."""
    path = sumolib.checkBinary(name)
    if os.path.isabs(path) and os.path.exists(path):
        return path
    found = shutil.which(path)
    if found is None:
        raise SumoError(name, "SUMO tool not found", "reinstall the pinned eclipse-sumo wheel")
    return found


def sumo_message(text: str) -> str:
    """The first 'Error:' line SUMO printed, or its last non-empty line."""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    for line in lines:
        if line.startswith("Error:"):
            return line.removeprefix("Error:").strip()
    return lines[-1] if lines else "failed without a message"


def run_tool(name: str, args: list[str], where: str, cwd: Path | None = None) -> str:
    """Run a SUMO tool with an argument list (never a split string); return stdout."""
    proc = subprocess.run(
        [binary(name), *args], capture_output=True, text=True, cwd=cwd, check=False
    )
    if proc.returncode != 0:
        raise SumoError(where, f"{name} failed: {sumo_message(proc.stderr + proc.stdout)}",
                        "fix the file SUMO names and try again")
    return proc.stdout


def netconvert(args: list[str], where: str, cwd: Path | None = None) -> str:
    """Run netconvert with the given arguments (see ``netconvert --help``)."""
    return run_tool("netconvert", args, where, cwd)


def check_loads(net_path: Path) -> None:
    """Load a network in ``sumo`` (no vehicles, one second); raise SumoError if it refuses."""
    run_tool("sumo", ["--net-file", str(net_path), "--end", "1", "--no-step-log", "true",
                      "--duration-log.disable", "true", "--no-warnings", "true"],
             where=str(net_path))


def netedit_command(net_path: Path) -> list[str]:
    """The command line that opens ``net_path`` in the wheel's netedit."""
    return [binary("netedit"), "--sumo-net-file", str(net_path)]


def run_netedit(net_path: Path) -> int:
    """Open netedit on ``net_path`` and wait until the user closes it; return its status."""
    return subprocess.run(netedit_command(net_path), check=False).returncode
