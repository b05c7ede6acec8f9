"""Hypothesis settings profiles for the property tests.

``ci`` (the default): a fixed set of examples (``derandomize``, no example
database), small enough that the whole suite stays quick. ``thorough``: ten
times the examples on fresh random draws, for a deliberate search::

    python -m pytest tests/test_properties.py --hypothesis-profile=thorough

Each property test takes a share of the profile's ``max_examples`` (the
solver properties, which run every method, a smaller one), so a profile
scales all of them.
"""
from __future__ import annotations

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", max_examples=100, derandomize=True, database=None, deadline=None,
    suppress_health_check=[HealthCheck.too_slow], print_blob=True)
settings.register_profile(
    "thorough", max_examples=1000, deadline=None,
    suppress_health_check=[HealthCheck.too_slow], print_blob=True)


def pytest_configure(config):
    # --hypothesis-profile (handled by Hypothesis's own plugin) wins; else ci.
    if not config.getoption("--hypothesis-profile", default=None):
        settings.load_profile("ci")
