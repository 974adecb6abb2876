"""policies/: actor-critic TensorDict modules, PPO through the shared backbone, SceneEncoder cache."""
from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from policies import ACTION_KEYS, LOG_PROB_KEYS, SceneEncoder, build_actor_critic, deterministic_actions
from segmentation.backbone import SparseUNet
from src.core.errors import GrabsError

torch.set_num_threads(1)
A, T, K, N = 4, 3, 64, 500
TINY = {"transformer": dict(feature_dim=16, trunk_hidden=32, n_queries=4, n_heads=4, ffn_dim=32, n_layers=1),
        "pointnet": dict(feature_dim=16, trunk_hidden=32, point_mlp=[16, 32]),
        "random": {}}
LEARNED = ["transformer", "pointnet"]


def make_encoder(seed: int = 0) -> SceneEncoder:
    torch.manual_seed(seed)
    enc = SceneEncoder(SparseUNet(4, [8, 16], 16, voxel_size=0.2))
    enc.set_scene(torch.rand(N, 3) * torch.tensor([4.0, 4.0, 2.0]))
    return enc


def make_obs(*batch: int, seed: int = 1) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    valid = torch.rand(*batch, K, generator=g) < 0.7
    valid[..., 0] = True
    return {"points": torch.randn(*batch, K, 3, generator=g) * valid.unsqueeze(-1),
            "valid": valid,
            "point_index": torch.randint(0, N, (*batch, K), generator=g) * valid,
            "container": torch.randn(*batch, 3, generator=g)}


def build(kind: str, seed: int = 0):
    enc = make_encoder(seed)
    actor, critic = build_actor_critic({"kind": kind, **TINY[kind]}, enc)
    return enc, actor, critic


def rollout_td(actor, seed: int = 1) -> TensorDict:
    """[A, T] data as a collector would store it (actions sampled without grad)."""
    td = TensorDict(make_obs(A, T, seed=seed), batch_size=[A, T])
    with torch.no_grad():
        actor(td)
    done = torch.zeros(A, T, 1, dtype=torch.bool)
    done[:, -1] = True
    td["next"] = TensorDict({**make_obs(A, T, seed=seed + 1), "reward": torch.randn(A, T, 1),
                             "done": done, "terminated": done.clone()}, batch_size=[A, T])
    return td


@pytest.mark.parametrize("kind", ["transformer", "pointnet", "random"])
def test_actor_and_critic_shapes(kind):
    _, actor, critic = build(kind)
    td = TensorDict(make_obs(A), batch_size=[A])
    with torch.no_grad():
        actor(td)
    move, size = td[ACTION_KEYS[0]], td[ACTION_KEYS[1]]
    assert move.shape == size.shape == (A,) and move.dtype == size.dtype == torch.int64
    assert ((move >= 0) & (move < 5)).all() and ((size >= 0) & (size < 3)).all()
    for key in LOG_PROB_KEYS:
        assert td[key].shape == (A,) and torch.isfinite(td[key]).all() and (td[key] <= 0).all()

    td2 = TensorDict(make_obs(A, T), batch_size=[A, T])
    with torch.no_grad():
        value = critic(td2)["state_value"]
        flat = critic(td2.reshape(-1).clone())["state_value"]
    assert value.shape == (A, T, 1) and torch.isfinite(value).all()
    torch.testing.assert_close(value.reshape(-1, 1), flat)


@pytest.mark.parametrize("kind", ["transformer", "pointnet", "random"])
def test_deterministic_actions_are_the_modes(kind):
    _, actor, _ = build(kind)
    td = deterministic_actions(actor, TensorDict(make_obs(A), batch_size=[A]))
    assert torch.equal(td[ACTION_KEYS[0]], td["params", "move", "logits"].argmax(-1))
    assert torch.equal(td[ACTION_KEYS[1]], td["params", "size", "logits"].argmax(-1))


@pytest.mark.parametrize("kind", LEARNED)
def test_ppo_step_trains_trunk_and_backbone(kind):
    enc, actor, critic = build(kind)
    td = rollout_td(actor)
    enc.invalidate()  # GAE's (vmapped) critic call then runs the backbone itself
    GAE(gamma=0.9, lmbda=0.5, value_network=critic)(td)
    assert td["advantage"].shape == td["value_target"].shape == (A, T, 1)

    loss_fn = ClipPPOLoss(actor, critic, clip_epsilon=0.2, entropy_coeff=0.1, critic_coeff=1.0)
    assert loss_fn.tensor_keys.sample_log_prob == list(LOG_PROB_KEYS)
    keep = ["points", "valid", "point_index", "container", *ACTION_KEYS, *LOG_PROB_KEYS, "advantage", "value_target"]
    batch = td.reshape(-1).select(*keep)
    out = loss_fn(batch)
    # rollout == update: the stored log-probs are reproduced exactly before any step
    assert float(out["kl_approx"]) == pytest.approx(0.0, abs=1e-6)
    assert float(out["clip_fraction"]) == 0.0

    net = actor.module[0].module.net
    before = {"trunk": net.trunk[0].weight.detach().clone(),
              "backbone": enc.backbone.stem.weight.detach().clone()}
    opt = torch.optim.Adam(loss_fn.parameters(), lr=1e-3)
    (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
    assert enc.backbone.stem.weight.grad is not None and net.move_head.weight.grad is not None
    opt.step()
    assert not torch.equal(before["trunk"], net.trunk[0].weight)
    assert not torch.equal(before["backbone"], enc.backbone.stem.weight)


def test_random_policy_is_uniform_and_parameter_free():
    _, actor, critic = build("random")
    assert not list(actor.parameters()) and not list(critic.parameters())
    td = rollout_td(actor)
    torch.testing.assert_close(td[LOG_PROB_KEYS[0]], torch.full((A, T), math.log(1 / 5)))
    torch.testing.assert_close(td[LOG_PROB_KEYS[1]], torch.full((A, T), math.log(1 / 3)))
    GAE(gamma=0.9, lmbda=0.5, value_network=critic)(td)
    assert (td["state_value"] == 0).all()
    out = ClipPPOLoss(actor, critic, clip_epsilon=0.2, entropy_coeff=0.1, critic_coeff=1.0)(td.reshape(-1))
    assert not out["loss_objective"].requires_grad  # nothing to train


@pytest.mark.parametrize("kind", LEARNED)
def test_outputs_ignore_padding(kind):
    _, actor, critic = build(kind)
    obs = make_obs(A)
    obs["valid"][1] = False  # a container with no valid point must still give finite outputs
    g = torch.Generator().manual_seed(7)
    other = {k: v.clone() for k, v in obs.items()}
    pad = ~obs["valid"]
    other["points"][pad] = torch.randn(int(pad.sum()), 3, generator=g) * 10
    other["point_index"][pad] = torch.randint(0, N, (int(pad.sum()),), generator=g)
    net = actor.module[0].module.net
    with torch.no_grad():
        a = net.policy(**obs), net.value(**obs)
        b = net.policy(**other), net.value(**other)
    for x, y in zip([*a[0], a[1]], [*b[0], b[1]]):
        assert torch.isfinite(x).all()
        torch.testing.assert_close(x, y)


def test_scene_encoder_cache():
    enc = make_encoder()
    idx = torch.randint(0, N, (2, 3, K))
    with torch.no_grad():
        first, second = enc.scene_features(), enc.scene_features()
        assert first is second  # cached
        fresh = enc.backbone([enc.scene])[0]
        torch.testing.assert_close(enc(idx), fresh[idx])
    assert enc(idx).shape == (2, 3, K, enc.out_dim)
    with_grad = enc.scene_features()
    assert with_grad.requires_grad and with_grad is not first
    torch.testing.assert_close(with_grad.detach(), first)

    # a parameter update or a new scene invalidates the cache
    with torch.no_grad():
        enc.backbone.head.bias.add_(1.0)
        assert not torch.equal(enc.scene_features(), first)
        enc.set_scene(torch.rand(N, 3) * 4)
        assert enc.scene_features().shape == first.shape
        cached = enc.scene_features()
        enc.invalidate()
        assert enc.scene_features() is not cached


def test_scene_encoder_needs_a_scene():
    enc = SceneEncoder(SparseUNet(4, [8, 16], 16, voxel_size=0.2))
    with pytest.raises(GrabsError, match="set_scene"):
        enc(torch.zeros(2, K, dtype=torch.long))
    with pytest.raises(GrabsError):
        enc.set_scene(torch.zeros(5, 2))


def test_bad_config():
    enc = make_encoder()
    with pytest.raises(GrabsError, match="unknown policy.kind"):
        build_actor_critic({"kind": "lstm"}, enc)
    with pytest.raises(GrabsError, match="n_queries"):
        build_actor_critic({"kind": "transformer", "feature_dim": 16, "trunk_hidden": 16}, enc)


@pytest.mark.parametrize("kind", ["transformer", "pointnet", "random"])
def test_builds_from_the_config_files(kind):
    folder = Path(__file__).resolve().parents[2] / "configs" / "policy"
    cfg = OmegaConf.merge(OmegaConf.load(folder / "_base.yaml"), OmegaConf.load(folder / f"{kind}.yaml"))
    enc = make_encoder()
    actor, critic = build_actor_critic(cfg, enc)
    td = TensorDict(make_obs(A), batch_size=[A])
    with torch.no_grad():
        actor(td)
        value = critic(td)["state_value"]
    move, size = td[ACTION_KEYS[0]], td[ACTION_KEYS[1]]
    assert ((move >= 0) & (move < 5)).all() and ((size >= 0) & (size < 3)).all() and value.shape == (A, 1)
    if kind == "random":          # uniform over 5 moves and 3 sizes, a zero critic, nothing to train
        torch.testing.assert_close(td[LOG_PROB_KEYS[0]], torch.full((A,), -math.log(5)))
        torch.testing.assert_close(td[LOG_PROB_KEYS[1]], torch.full((A,), -math.log(3)))
        assert (value == 0).all() and not list(actor.parameters())
    else:                         # the file's sizes built the networks: its feature width is in them
        shared = {id(p) for p in enc.parameters()}
        own = [p for p in actor.parameters() if id(p) not in shared]
        assert own and any(int(cfg.feature_dim) in p.shape for p in own)
        assert torch.isfinite(value).all() and (td[LOG_PROB_KEYS[0]] < 0).all()


def test_shared_grad_pass_runs_the_backbone_once_per_update():
    """With share_grad_pass, the actor's and the critic's forward of one minibatch share one
    backbone pass; an optimiser step (parameter versions change) starts a new one."""
    torch.manual_seed(0)
    backbone = SparseUNet(4, [8, 16], 16, voxel_size=0.2)
    enc = SceneEncoder(backbone, share_grad_pass=True)
    enc.set_scene(torch.rand(300, 3) * 2)
    calls = []
    backbone.register_forward_hook(lambda *a: calls.append(1))
    a, b = enc(torch.arange(10)), enc(torch.arange(5, 15))
    assert len(calls) == 1 and torch.equal(a[5:], b[:5])
    (a.sum() + b.sum()).backward()
    opt = torch.optim.SGD(backbone.parameters(), lr=0.1)
    opt.step()
    enc(torch.arange(10))
    assert len(calls) == 2


@pytest.mark.parametrize("kind", ["transformer", "pointnet", "random"])
def test_device_policy_on_the_cpu_is_the_actor(kind):
    """DevicePolicy (networks on a device, draws on the CPU) computes exactly what the actor does
    when that device is the CPU: same logits, same sampled actions for the same seed, same modes."""
    from policies import DevicePolicy
    from src.core.device import CPU

    _, actor, _ = build(kind)
    obs = make_obs(A)
    policy = DevicePolicy(actor, CPU)
    assert set(policy.in_keys) <= {"points", "valid", "point_index", "container"}
    for deterministic in (False, True):
        outs = []
        for run in (actor, policy):
            torch.manual_seed(7)
            td = TensorDict(dict(obs), batch_size=[A])
            with torch.no_grad():
                outs.append(deterministic_actions(run, td) if deterministic else run(td))
        ref, got = outs
        for key in (*ACTION_KEYS, *LOG_PROB_KEYS, ("params", "move", "logits"), ("params", "size", "logits")):
            assert torch.equal(ref[key], got[key]), key
            assert got[key].device == CPU
