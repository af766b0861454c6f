"""Test configuration: hypothesis runs derandomized, so the suite is deterministic like the package."""

from hypothesis import settings

settings.register_profile("deterministic", derandomize=True, print_blob=True)
settings.load_profile("deterministic")
