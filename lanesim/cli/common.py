"""Small pieces the sub-commands share: argument checks, the display check, tables."""

from __future__ import annotations

import argparse
import math
import os
import socket
import sys
from pathlib import Path


def _whole_number(text: str, minimum: int, rule: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"{text!r} {rule}")
    return value


def positive_int(text: str) -> int:
    return _whole_number(text, 1, "must be at least 1")


def non_negative_int(text: str) -> int:
    return _whole_number(text, 0, "must not be negative")


def seed_number(text: str) -> int:
    """A seed within the cap ``batch``, ``warm``, ``run`` and ``eval`` share (SUMO's seed
    is 32-bit, and seed ``s`` owns SUMO seeds ``s·1000 …``)."""
    from lanesim.experiments.batch.spec import MAX_SEED

    seed = non_negative_int(text)
    if seed > MAX_SEED:
        raise argparse.ArgumentTypeError(f"{text!r}: seeds go up to {MAX_SEED}")
    return seed


def episode_timeout(text: str) -> float:
    """Seconds an episode may run, 0 (the default limit) up to the spec's cap."""
    from lanesim.experiments.batch.spec import MAX_EPISODE_TIMEOUT_S

    value = finite_float(text)
    if not 0 <= value <= MAX_EPISODE_TIMEOUT_S:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not between 0 (the default limit) and {MAX_EPISODE_TIMEOUT_S:g} s "
            "(ten days)")
    return value


def finite_float(text: str) -> float:
    """A float option; 'nan' and 'inf' parse as floats but are no use as a value."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def display_problem() -> str | None:
    """Why no window can open here, or None when a display answers.

    An unset or dead ``DISPLAY`` must be caught before SUMO starts: sumo-gui
    then exits at once and TraCI keeps retrying to connect to it.
    """
    if sys.platform in ("darwin", "win32"):
        return None
    wayland = os.environ.get("WAYLAND_DISPLAY")
    if wayland:
        runtime = os.environ.get("XDG_RUNTIME_DIR", f"/run/user/{os.getuid()}")
        if (Path(runtime) / wayland).exists():
            return None
    display = os.environ.get("DISPLAY")
    if not display:
        return "no display here: DISPLAY and WAYLAND_DISPLAY are unset"
    host, _, screen = display.rpartition(":")
    try:
        number = int(screen.split(".")[0])
    except ValueError:
        return f"DISPLAY={display!r} is not a display name"
    try:
        if host in ("", "unix"):
            _connect_unix(f"/tmp/.X11-unix/X{number}")
        else:
            socket.create_connection((host.removeprefix("tcp/"), 6000 + number),
                                     timeout=2).close()
    except OSError as err:
        return f"the display DISPLAY={display!r} does not answer ({err.strerror or err})"
    return None


def _connect_unix(path: str) -> None:
    """Connect to an X server's socket: the file, else Linux's abstract one of that name."""
    error: OSError | None = None
    for address in (path, "\0" + path):
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
            sock.settimeout(2)
            try:
                sock.connect(address)
                return
            except OSError as err:
                error = error or err
    raise error  # type: ignore[misc]
