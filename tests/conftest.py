"""Shared fixtures."""

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded random generator, so random cases are reproducible."""
    return np.random.default_rng(20261212)
