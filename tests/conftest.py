"""Test configuration: hypothesis runs derandomized, so the suite is deterministic like the package;
under pytest-xdist (``make test`` runs ``-n auto --dist loadgroup``) the SITL tests, which bind
UDP/TCP ports and start ArduCopter, stay together on one worker."""

import pytest
from hypothesis import settings

settings.register_profile("deterministic", derandomize=True, print_blob=True)
settings.load_profile("deterministic")

_SERIAL_MODULES = ("test_sitl.py", "test_sitl_errors.py", "test_sitl_fuzz.py")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in _SERIAL_MODULES:
            item.add_marker(pytest.mark.xdist_group("sitl"))
