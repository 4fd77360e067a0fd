"""Errors a user can act on.

Every mistake a user can make (a missing file, malformed XML or TOML, an unknown
key, a value out of range, an unknown agent) is raised as a :class:`LanesimError`
naming *where* it happened, *what* is wrong and a *hint* on how to fix it. The
CLI turns it into the single line ``lanesim: error: <where>: <what> (<hint>)``
and exit status 2; Python callers get an ordinary exception.
"""

from __future__ import annotations


class LanesimError(Exception):
    """A problem the user can fix; rendered by the CLI as one line."""

    def __init__(self, where: str, what: str, hint: str = "") -> None:
        self.where = str(where)
        self.what = what
        self.hint = hint
        super().__init__(self.line())

    def __reduce__(self):
        # Picklable, so an error raised in a worker process reaches the parent intact.
        return (type(self), (self.where, self.what, self.hint))

    def line(self) -> str:
        hint = f" ({one_line(self.hint)})" if self.hint else ""
        return f"{one_line(self.where)}: {one_line(self.what)}{hint}"


def one_line(text: str) -> str:
    """``text`` on one line: a message quoted from SUMO or ffmpeg may hold several."""
    return " ".join(str(text).split())


class SumoError(LanesimError):
    """SUMO refused something; ``what`` carries SUMO's own message."""
