"""`prior.ema_decay` (our option): the stage's result and its validation use the weight average,
which a split run resumes exactly; the helper restores a network's own weights."""
import pytest
import torch

from priors.bundle import load_prior_bundle
from src.core.config import load_config
from src.core.weight_average import make_average, weights_of
from src.stages.prior import train_prior


def test_the_average_follows_and_the_network_gets_its_weights_back():
    assert make_average(torch.nn.Linear(2, 2), 0.0) is None
    with pytest.raises(ValueError, match="ema_decay"):
        make_average(torch.nn.Linear(2, 2), 1.0)
    net = torch.nn.Sequential(torch.nn.Linear(3, 3), torch.nn.BatchNorm1d(3))
    average = make_average(net, 0.5)
    start = net[0].weight.detach().clone()
    with torch.no_grad():
        net[0].weight.add_(1.0)
    average.update_parameters(net)
    torch.testing.assert_close(average.module[0].weight, start + 0.5)   # halfway to the new weights
    own = {k: v.clone() for k, v in net.state_dict().items()}
    with weights_of(net, average):
        torch.testing.assert_close(net[0].weight, start + 0.5)
    assert all(torch.equal(own[k], v) for k, v in net.state_dict().items())


def _args(tmp_path, name, iterations):
    return ["experiment=smoke", "prior=ae", "prior.stages=[orientation,generative]", "prior.ema_decay=0.5",
            f"prior.iterations={iterations}", f"data.cache_dir={tmp_path / 'cache'}", f"run.root={tmp_path}", f"run.name={name}"]


def test_the_bundle_holds_the_average_and_a_split_run_equals_a_straight_one(tmp_path):
    train_prior(load_config(_args(tmp_path, "straight", 4)), tmp_path / "straight")
    train_prior(load_config(_args(tmp_path, "split", 2)), tmp_path / "split")
    train_prior(load_config(_args(tmp_path, "split", 4)), tmp_path / "split")
    states = {d: torch.load(tmp_path / d / "checkpoints" / "generative.pt", weights_only=True) for d in ("straight", "split")}
    for key, value in states["straight"]["ema"].items():
        torch.testing.assert_close(states["split"]["ema"][key], value)
    bundle = load_prior_bundle(tmp_path / "straight")["shape_prior"].state_dict()
    ema, raw = states["straight"]["ema"], states["straight"]["model"]
    assert all(torch.equal(bundle[k], ema[f"module.{k}"]) for k in bundle)
    assert any(not torch.equal(raw[k], ema[f"module.{k}"]) for k in raw if raw[k].is_floating_point())
