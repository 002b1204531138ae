import numpy as np
import pytest

# Before any test builds a world: importing torchvision after PyBullet's EGL plugin has loaded
# segfaults (its triton LLVM clashes with Mesa's), and one pytest process runs both.
import detectors.predictor  # noqa: F401
from app.sim import BulletClient


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def sim():
    with BulletClient() as client:
        yield client
