"""Shared fixtures and hypothesis settings for the binding's tests."""

import os

import pytest
from hypothesis import HealthCheck, settings

import fourbar

# CI has 2 cores shared with the Rust build: keep property tests short and deterministic.
settings.register_profile(
    "ci",
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session")
def robot() -> fourbar.Robot:
    """The thesis robot (Table 2.1)."""
    return fourbar.Robot()
