"""Loaded by child Python processes of a test not marked ``sumo`` (tests/conftest.py puts
this folder on their PYTHONPATH): the same tripwire as in the test's own process."""

import os

if os.environ.get("LANESIM_TEST_SUMO_GUARD") == "1":
    from tests.sumo_tripwire import install

    install()
