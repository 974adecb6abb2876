"""The container agent's actor-critics (paper §3.3 f_pol) as TorchRL/TensorDict modules."""
from policies.build import (ACTION_KEYS, KINDS, LOG_PROB_KEYS, OBS_KEYS, VALUE_KEY, DevicePolicy, build_actor_critic,
                            build_net, deterministic_actions)
from policies.pointnet import PointNetActorCritic
from policies.scene_encoder import SceneEncoder
from policies.transformer import TransformerActorCritic

__all__ = ["ACTION_KEYS", "KINDS", "LOG_PROB_KEYS", "OBS_KEYS", "VALUE_KEY", "DevicePolicy", "PointNetActorCritic", "SceneEncoder",
           "TransformerActorCritic", "build_actor_critic", "build_net", "deterministic_actions"]
