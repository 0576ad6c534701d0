import numpy as np
import pytest


@pytest.fixture(autouse=True)
def _global_rng_untouched():
    """No code under test may draw from, or reseed, numpy's global RNG."""
    before = np.random.get_state()
    yield
    after = np.random.get_state()
    assert before[0] == after[0] and np.array_equal(before[1], after[1]) and before[2:] == after[2:], (
        "numpy's global random state changed"
    )
