"""Test configuration: hypothesis runs derandomized, so the suite is deterministic like the package;
under pytest-xdist (``make test`` runs ``-n auto --dist loadgroup``) the SITL tests that bind
UDP/TCP ports on this machine's loopback stay together on one worker (those flying ArduCopter in
their own network namespace, ``tests/ardupilot_run.py``, need not)."""

import pytest
from hypothesis import settings

settings.register_profile("deterministic", derandomize=True, print_blob=True)
settings.load_profile("deterministic")

_SERIAL_MODULES = ("test_sitl.py", "test_sitl_errors.py", "test_sitl_fuzz.py")
_FIRST = ("test_sitl_sysid.py", "test_identify_sitl_log.py", "test_sitl.py", "test_fuzz_inputs.py",
          "test_fuzz_flight.py")  # fmt: skip
"""The modules of the longest tests (the ArduCopter SystemID chain 3.5 minutes, the committed
log's identification 2.5, the ArduCopter flight of test_sitl.py and the fuzzers 0.5-1.5 each),
collected first so that the workers share them out early instead of the suite ending on one."""


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in _SERIAL_MODULES:
            item.add_marker(pytest.mark.xdist_group("sitl"))
    items.sort(key=lambda item: _FIRST.index(item.path.name) if item.path.name in _FIRST else len(_FIRST))
