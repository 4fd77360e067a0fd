"""The tripwire that keeps ``make test-fast`` honest: a test not marked ``sumo`` that
starts SUMO (libsumo, TraCI or one of its binaries) fails at once, naming the marker.

It replaces the entry points a simulation starts through with one that raises
:class:`SumoNotMarked` and records that it did, so the test fails even where the code
under test turns the exception into an error of its own. Tests marked ``sumo`` never
see it and run the real thing.
"""

from __future__ import annotations

import os

MESSAGE = ("this test runs SUMO: mark it @pytest.mark.sumo "
           "(or pytestmark = pytest.mark.sumo for the module)")
#: Set when the tripwire fired in this process.
tripped: list[str] = []


class SumoNotMarked(RuntimeError):
    """A test that is not marked ``sumo`` tried to run SUMO."""


#: A child process records a trip in this file (named by its parent test), so the test
#: fails even when the child's failure was turned into an error row.
TRIP_FILE_VARIABLE = "LANESIM_TEST_SUMO_TRIPS"


def _refuse(*args, **kwargs):
    tripped.append(MESSAGE)
    trips = os.environ.get(TRIP_FILE_VARIABLE)
    if trips:
        with open(trips, "a") as f:
            f.write(f"{os.getpid()}\n")
    raise SumoNotMarked(MESSAGE)


def entry_points() -> list[tuple[object, str]]:
    """(module, attribute) of every way lanesim starts SUMO."""
    import libsumo
    import sumolib
    import traci

    return [(libsumo, "start"), (libsumo, "load"), (traci, "start"), (sumolib, "checkBinary")]


def install(monkeypatch=None) -> None:
    """Put the tripwire in place: through ``monkeypatch`` (undone after the test) or for
    the rest of this process (a child process of the test)."""
    for module, name in entry_points():
        if monkeypatch is None:
            setattr(module, name, _refuse)
        else:
            monkeypatch.setattr(module, name, _refuse)
