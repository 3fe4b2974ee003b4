import copy
from pathlib import Path

import pytest

CASES = Path(__file__).resolve().parent.parent / "python" / "mpsflow" / "cases"

BASE = {
    "case": {"name": "t", "dim": 2},
    "tank": {"min": [0.0, 0.0], "max": [0.4, 0.5]},
    "fluid": [{"min": [0.0, 0.0], "max": [0.4, 0.3]}],
    "numerics": {"l0": 0.01},
    "time": {"end": 1.0},
}


@pytest.fixture
def base():
    """A valid 2D case dict (hydrostatic tank) to mutate."""
    return copy.deepcopy(BASE)


@pytest.fixture
def cases_dir():
    return CASES
