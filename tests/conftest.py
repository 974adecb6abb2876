import os

import numpy as np
import pytest

os.environ.setdefault("WANDB_MODE", "disabled")


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture
def smoke_cfg():
    from src.core.config import load_config

    return load_config(["experiment=smoke"])
