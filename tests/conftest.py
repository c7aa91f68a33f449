import os

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DIAGRAMS = os.path.join(ROOT, "diagrams")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def scenario_path(name):
    return os.path.join(DIAGRAMS, name)
