"""Wrap an actor-critic into TorchRL modules: `build_actor_critic(policy_cfg, scene_encoder)`.

actor:  ProbabilisticActor, CompositeDistribution of two Categorical heads. Reads OBS_KEYS,
        writes LOGIT_KEYS, ACTION_KEYS and LOG_PROB_KEYS (per head, composite_lp_aggregate off).
        Samples by default; under `set_exploration_type(DETERMINISTIC)` takes each head's mode.
critic: ValueOperator reading OBS_KEYS, writing "state_value" (..., 1).
Both wrap the same `ActorCritic`, so the SceneEncoder, the trunk and the backbone are shared.
`DevicePolicy(actor, device, amp)` is the actor as collection runs it: networks on `device`, the
env's data and the action draws on the CPU.
"""
from __future__ import annotations

from typing import Any, Mapping

import torch
from tensordict import TensorDictBase
from tensordict.nn import (CompositeDistribution, InteractionType, TensorDictModule, TensorDictModuleBase,
                           composite_lp_aggregate)
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import ProbabilisticActor, ValueOperator

from policies.heads import ActorCritic
from policies.pointnet import PointNetActorCritic
from policies.random_policy import RandomPolicy, ZeroCritic
from policies.scene_encoder import SceneEncoder
from policies.transformer import TransformerActorCritic
from src.core.device import CPU, autocast, to_device
from src.core.errors import GrabsError

KINDS = ("transformer", "pointnet", "random")
OBS_KEYS = ("points", "valid", "point_index", "container")
ACTION_KEYS = (("action", "move"), ("action", "size"))
LOG_PROB_KEYS = (("action", "move_log_prob"), ("action", "size_log_prob"))
LOGIT_KEYS = (("params", "move", "logits"), ("params", "size", "logits"))
VALUE_KEY = "state_value"


class _NetHead(nn.Module):
    """Observations -> one output of a shared ActorCritic: `policy` (move, size logits) or `value` (..., 1)."""

    def __init__(self, net: ActorCritic, method: str) -> None:
        super().__init__()
        self.net, self.method = net, method

    def forward(self, points, valid, point_index, container):
        return getattr(self.net, self.method)(points, valid, point_index, container)


def _get(cfg: Mapping[str, Any], key: str) -> Any:
    if key not in cfg or cfg[key] is None:
        raise GrabsError(f"policy.{key} is missing (needed by policy.kind={cfg.get('kind')})")
    return cfg[key]


def build_net(policy_cfg: Mapping[str, Any], scene_encoder: SceneEncoder | None) -> ActorCritic | None:
    """The plain nn.Module actor-critic for `policy_cfg.kind` (None for `random`)."""
    kind = policy_cfg.get("kind")
    if kind not in KINDS:
        raise GrabsError(f"unknown policy.kind '{kind}', expected one of {', '.join(KINDS)}")
    if kind == "random":
        return None
    if scene_encoder is None:
        raise GrabsError(f"policy.kind={kind} needs a SceneEncoder (the shared backbone)")
    common = dict(feature_dim=int(_get(policy_cfg, "feature_dim")), trunk_hidden=int(_get(policy_cfg, "trunk_hidden")))
    if kind == "transformer":
        return TransformerActorCritic(scene_encoder, n_queries=int(_get(policy_cfg, "n_queries")),
                                      n_heads=int(_get(policy_cfg, "n_heads")), ffn_dim=int(_get(policy_cfg, "ffn_dim")),
                                      n_layers=int(_get(policy_cfg, "n_layers")), **common)
    return PointNetActorCritic(scene_encoder, point_mlp=tuple(_get(policy_cfg, "point_mlp")), **common)


def make_actor(logits_module: nn.Module, in_keys: tuple[str, ...] = OBS_KEYS) -> ProbabilisticActor:
    """ProbabilisticActor over `logits_module(*in_keys) -> (move logits (..., 5), size logits (..., 3))`."""
    module = TensorDictModule(logits_module, in_keys=list(in_keys), out_keys=list(LOGIT_KEYS))
    return ProbabilisticActor(
        module,
        in_keys=["params"],
        out_keys=list(ACTION_KEYS),
        distribution_class=CompositeDistribution,
        distribution_kwargs={
            "distribution_map": {"move": torch.distributions.Categorical, "size": torch.distributions.Categorical},
            "name_map": {"move": ACTION_KEYS[0], "size": ACTION_KEYS[1]},
        },
        return_log_prob=True,
        # Sample unless a caller asks for DETERMINISTIC: a plain env.rollout(actor) must explore.
        default_interaction_type=InteractionType.RANDOM,
    )


def _refuse_aggregated_log_probs() -> None:
    if composite_lp_aggregate(nowarn=True):
        raise GrabsError("tensordict composite_lp_aggregate is on; the policies write per-head log-probs "
                         f"{LOG_PROB_KEYS} and need it off (the default)")


def random_actor_critic() -> tuple[ProbabilisticActor, ValueOperator]:
    """The parameter-free uniform actor and a critic that returns 0 (`policy.kind=random`)."""
    _refuse_aggregated_log_probs()
    return make_actor(RandomPolicy(), in_keys=("container",)), ValueOperator(ZeroCritic(), in_keys=["container"])


def build_actor_critic(policy_cfg: Mapping[str, Any], scene_encoder: SceneEncoder | None
                       ) -> tuple[ProbabilisticActor, ValueOperator]:
    """(actor, critic) for `policy_cfg.kind` in transformer | pointnet | random.

    `random`: `random_actor_critic()` (scene_encoder unused).
    """
    _refuse_aggregated_log_probs()
    net = build_net(policy_cfg, scene_encoder)
    if net is None:
        return random_actor_critic()
    actor = make_actor(_NetHead(net, "policy"))
    critic = ValueOperator(_NetHead(net, "value"), in_keys=list(OBS_KEYS), out_keys=[VALUE_KEY])
    return actor, critic


@torch.no_grad()
def deterministic_actions(actor: ProbabilisticActor, td: TensorDictBase) -> TensorDictBase:
    """Run `actor` on `td` taking each head's mode (argmax logits); for evaluation."""
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        return actor(td)


class DevicePolicy(TensorDictModuleBase):
    """`actor` for an env on the CPU whose networks live on `device` (e.g. `env.rollout(DevicePolicy(...))`).

    The observations go to `device`, where the deterministic part (the networks, under
    `autocast(device, amp)`) gives the distribution parameters; those come back to the CPU as
    float32, and the actor's sampling module draws the actions there with the global CPU RNG (a
    seed gives the same draws on every device) and writes actions and log-probs into the env's
    tensordict. With `device` the CPU this computes exactly what `actor(td)` does.
    """

    def __init__(self, actor: ProbabilisticActor, device: torch.device, amp: str = "off") -> None:
        super().__init__()
        self.actor, self.net_device, self.amp = actor, device, amp
        self.in_keys, self.out_keys = list(actor.det_part.in_keys), list(actor.out_keys)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        det = self.actor.det_part
        obs = to_device(tensordict.select(*det.in_keys), self.net_device)
        with autocast(self.net_device, self.amp):
            params = self.actor.get_dist_params(obs).select(*det.out_keys)
        tensordict.update(to_device(params, CPU).apply(lambda t: t.float()))
        return self.actor[-1](tensordict)
