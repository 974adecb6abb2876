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


@pytest.fixture(scope="module")
def smoke_rooms_cache(tmp_path_factory):
    """A private data cache holding the smoke-size synthetic rooms of the train and test splits."""
    from src.core.config import load_config
    from src.data.generate import generate_rooms
    from src.data.rooms import synthetic_rooms_dir

    cache = str(tmp_path_factory.mktemp("cache"))
    cfg = load_config(["experiment=smoke", f"data.cache_dir={cache}"])
    for split in ("train", "test"):
        generate_rooms(cfg.data, 0, split, int(cfg.data.scenes[split]), synthetic_rooms_dir(cfg.data, 0), progress=False)
    return cache
