import numpy as np
import pytest

from app.sim import BulletClient


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def sim():
    with BulletClient() as client:
        yield client
