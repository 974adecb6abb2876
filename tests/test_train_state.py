"""One save and resume for every training loop: each kind of state comes back as it was."""
import numpy as np
import pytest
import torch

from src.core.errors import GrabsError
from src.core.train_state import TORCH_RNG, resume_train_state, save_train_state


def _parts(seed: int) -> dict:
    torch.manual_seed(seed)
    net = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(net.parameters(), lr=0.1)
    net(torch.randn(4, 3)).sum().backward()
    opt.step()
    return {"model": net, "optimiser": opt, "scaler": torch.amp.GradScaler("cuda", enabled=False),
            "rng": np.random.default_rng(seed), "gen": torch.Generator().manual_seed(seed), "torch_rng": TORCH_RNG}


def test_every_kind_of_state_comes_back(tmp_path):
    saved = _parts(1)
    saved["rng"].random(5)
    torch.rand(3)
    path = save_train_state(tmp_path / "state.pt", "test-state", saved, epoch=4)
    expect = (saved["rng"].random(2), torch.rand(2, generator=saved["gen"]), torch.rand(2))
    other = _parts(2)
    state = resume_train_state(path, "test-state", other, required=("epoch",))
    assert state["epoch"] == 4
    for a, b in zip(saved["model"].parameters(), other["model"].parameters()):
        assert torch.equal(a, b)
    assert torch.equal(other["optimiser"].state_dict()["state"][0]["exp_avg"],
                       saved["optimiser"].state_dict()["state"][0]["exp_avg"])
    got = (other["rng"].random(2), torch.rand(2, generator=other["gen"]), torch.rand(2))
    for a, b in zip(expect, got):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_missing_checkpoint_missing_keys_and_optional_ones(tmp_path):
    assert resume_train_state(tmp_path / "none.pt", "test-state", _parts(0)) is None
    parts = _parts(0)
    path = save_train_state(tmp_path / "state.pt", "test-state", {"model": parts["model"]})
    with pytest.raises(GrabsError, match="incomplete test-state checkpoint: no optimiser"):
        resume_train_state(path, "test-state", {"model": parts["model"], "optimiser": parts["optimiser"]})
    assert resume_train_state(path, "test-state", {"model": parts["model"], "optimiser": parts["optimiser"]},
                              optional=("optimiser",)) is not None
    with pytest.raises(GrabsError, match="format is 'test-state', expected 'other'"):
        resume_train_state(path, "other", {"model": parts["model"]})
