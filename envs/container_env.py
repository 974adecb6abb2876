"""`ContainerEnv`: A cylinder container agents, one per block of the current scene (paper §3.3).

Batch size [A] (`rl.n_agents`). A reset without `"_reset"` moves to the next scene (in a seeded
order): anchors by farthest point sampling, blocks, containers at the anchors with the initial
radius. A partial reset (`"_reset"` (A, 1)) restarts only those agents, in the same scene.

Observation (per agent):
    points       (A, K, 3) float32  container points relative to (C_x, C_y, floor); zeros at padding
    valid        (A, K)    bool     real slots (K = policy.n_points; containers with more points are sampled)
    point_index  (A, K)    int64    slot -> scene point index (0 at padding)
    container    (A, 3)    float32  (C_x - anchor_x, C_y - anchor_y, C_d)
    state        (A, 3)    float32  (C_x, C_y, C_d) in scene coordinates (reward cache, mask expansion)
    visit        (A,)      int64    the current scene's visit number (full resets since the run began)
    scene_index  (A,)      int64    the current scene's index into `scenes`
    full_resets  (A,)      int64    full resets of this env so far (a visit may be shown twice, see `VisitPlan`)
    blocks       (A,)      nested   what makes the agents' blocks: anchors, radius, floor, height cap,
                                    floor margin, structure planes (envs/blocks.py)
`visit` and `scene_index` are how a policy learns its scene (`policies.scene_policy.SceneFeed`),
and with "blocks" and the scene's points they give back a rollout's blocks (`envs.blocks.read_blocks`).
Action: ("action", "move") in {pause, +x, -x, +y, -y} by Δs, ("action", "size") in {keep, reduce,
enlarge} by ×ratio / ÷ratio, radius clamped to [min_radius, max_radius]. An action whose centre
leaves the block or whose container would hold <= `min_points` points is rejected (the container
stays). With `floor_margin` or `structure` (our options) the floor or the room's large planes
are not block members: no container holds them, and masks expanded over a block leave them out.
Reward is 0 here: the `PriorReward` transform writes it and `terminated`; `StepCounter`
writes `truncated`.
The env and its scene data live on the CPU whatever `device` the networks use: the policy takes
its observations to its own device and hands its actions back here on the CPU.

Visits: by default the full resets show visits 0, 1, 2, ... and the container slots are drawn from
one stream over the run. With a `VisitPlan` (the collector workers of `src/rl/collection.py`)
an env shows every `stride`-th visit from `first`, and each visit's draws are seeded by the visit,
so a visit's rollout does not depend on which process ran it or where a run was resumed.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Binary, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from envs.blocks import blocks_entry, blocks_spec, holdable_points, scene_blocks
from envs.container_geometry import block_anchors, container_slots, in_container
from envs.structure import StructurePlanes, plane_mask
from src.data.scene import Scene
from src.core.errors import GrabsError
from src.core.seeding import derive_seed

MOVES = torch.tensor([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


@dataclass(frozen=True)
class VisitPlan:
    """The visits one env shows: first, first + stride, ... (each visit's draws seeded by it).

    `lead_in` full resets show the first visit again before the plan advances: a torchrl
    collector resets its env once when it is built and again at the start of every batch
    (`reset_at_each_iter`), so its first batch is the env's second full reset."""
    first: int = 0
    stride: int = 1
    lead_in: int = 0

    def visit(self, reset: int) -> int:
        """The visit shown by the `reset`-th full reset (0-based)."""
        return self.first + self.stride * max(0, reset - self.lead_in)


class ContainerEnv(EnvBase):
    """`scenes`: a sequence of `Scene` (or of zero-argument callables returning one, for lazy loading)."""

    def __init__(self, scenes: Sequence[Scene | Callable[[], Scene]], *, n_agents: int = 50, n_points: int = 1024,
                 block_radius: float = 2.0, init_radius: float = 1.5, min_radius: float = 0.15,
                 max_radius: float = 1.5, max_height: float | None = 1.8, min_points: int = 50,
                 move_step: float = 0.3, resize_ratio: float = 0.75, seed: int = 0,
                 floor_margin: float | None = None, structure: StructurePlanes | None = None,
                 visits: VisitPlan | None = None):
        super().__init__(batch_size=torch.Size([n_agents]))
        if len(scenes) == 0:
            raise GrabsError("ContainerEnv needs at least one scene")
        if not 0 < resize_ratio < 1 or not 0 < min_radius <= init_radius <= max_radius:
            raise GrabsError(f"bad container sizes: ratio {resize_ratio}, radii {min_radius} <= {init_radius} <= {max_radius}")
        self.scenes, self.n_agents, self.k = scenes, int(n_agents), int(n_points)
        self.block_radius, self.init_radius = float(block_radius), float(init_radius)
        self.min_radius, self.max_radius = float(min_radius), float(max_radius)
        self.max_height = None if max_height is None else float(max_height)
        self.floor_margin = None if floor_margin is None else float(floor_margin)  # our option: no floor points
        self.structure = structure  # our option: no points of the room's large planes (envs/structure.py)
        self._structure_planes: dict[str, np.ndarray] = {}  # scene id -> (P, 4) planes
        self.min_points, self.move_step, self.ratio = int(min_points), float(move_step), float(resize_ratio)
        self.scene: Scene | None = None
        self.scenes_started = 0            # full resets so far (without a plan: the cursor of the seeded order)
        self.visits = visits
        self.visit, self.scene_index = -1, -1
        self._set_seed(seed)
        self._make_specs()

    # --- specs ---------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        a, k = self.n_agents, self.k
        self.observation_spec = Composite(
            points=Unbounded((a, k, 3), dtype=torch.float32),
            valid=Binary(n=k, shape=(a, k), dtype=torch.bool),
            point_index=Unbounded((a, k), dtype=torch.int64),
            container=Unbounded((a, 3), dtype=torch.float32),
            state=Unbounded((a, 3), dtype=torch.float32),
            visit=Unbounded((a,), dtype=torch.int64),
            scene_index=Unbounded((a,), dtype=torch.int64),
            full_resets=Unbounded((a,), dtype=torch.int64),
            blocks=blocks_spec(a, 0 if self.structure is None else self.structure.max_planes),
            shape=(a,))
        self.action_spec = Composite(
            action=Composite(move=Categorical(5, shape=(a,)), size=Categorical(3, shape=(a,)), shape=(a,)),
            shape=(a,))
        self.reward_spec = Unbounded((a, 1), dtype=torch.float32)
        self.done_spec = Composite(done=Categorical(2, shape=(a, 1), dtype=torch.bool),
                                   terminated=Categorical(2, shape=(a, 1), dtype=torch.bool),
                                   truncated=Categorical(2, shape=(a, 1), dtype=torch.bool), shape=(a,))

    # --- seeding and scenes --------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        self.seed = 0 if seed is None else int(seed)
        self._gen = self._first_generator(self.seed)

    def scene_order_index(self, visit: int) -> int:
        """Which scene the `visit`-th full reset shows: a seeded permutation per pass over the scenes."""
        n = len(self.scenes)
        perm = np.random.default_rng(derive_seed(self.seed, "scene-order", visit // n)).permutation(n)
        return int(perm[visit % n])

    def _load_scene(self) -> None:
        visit = self.scenes_started if self.visits is None else self.visits.visit(self.scenes_started)
        self.scenes_started += 1
        if self.visits is not None:   # this visit's own stream, whichever process shows it
            self._gen.manual_seed(derive_seed(self.seed, "container-env", visit))
        self.visit, self.scene_index = int(visit), self.scene_order_index(int(visit))
        item = self.scenes[self.scene_index]
        scene = item() if callable(item) else item
        self.xyz = torch.from_numpy(scene.points)
        self.floor = float(self.xyz[:, 2].min())
        # the points a container can hold: blocks (and so containers, and the masks expanded over
        # them) never include the others
        planes = None
        if self.structure is not None:  # seeded per scene, so a revisit reuses the first answer
            if scene.scene_id not in self._structure_planes:
                self._structure_planes[scene.scene_id] = self.structure.fit(
                    scene.points, seed=derive_seed(self.seed, "structure", scene.scene_id))
            planes = self._structure_planes[scene.scene_id]
        on_planes = None if planes is None else plane_mask(scene.points, planes, self.structure.distance)
        holdable = holdable_points(self.xyz, self.floor, self.floor_margin, on_planes)
        if int(holdable.sum()) <= self.min_points:
            raise GrabsError(f"scene {scene.scene_id}: {int(holdable.sum())} of its {scene.num_points} points can be held "
                             f"(floor margin and structure planes leave out the rest), a container needs > {self.min_points}")
        self.scene, self.holdable = scene, holdable
        members = torch.nonzero(holdable).flatten()
        self.anchors = block_anchors(self.xyz[members, :2], self.n_agents)
        # (A, Nb) scene indices (padding: masked by valid)
        self.block_index, self.block_valid = scene_blocks(self.xyz, holdable, self.anchors, self.block_radius)
        self.block_xyz = self.xyz[self.block_index]     # (A, Nb, 3), for the move checks
        s = self.structure
        self._blocks = blocks_entry(self.anchors, self.block_radius, self.floor, self.max_height, self.floor_margin,
                                    planes, 0 if s is None else s.max_planes, None if s is None else s.distance)
        self.cur_state = torch.zeros(self.n_agents, 3)
        self._obs = {"points": torch.zeros(self.n_agents, self.k, 3), "valid": torch.zeros(self.n_agents, self.k, dtype=torch.bool),
                     "point_index": torch.zeros(self.n_agents, self.k, dtype=torch.long)}

    # --- dynamics ------------------------------------------------------------------------------
    def _initial_state(self, rows: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.anchors[rows], torch.full((len(rows), 1), self.init_radius)], dim=1)

    def _observe(self, rows: torch.Tensor) -> None:
        """Re-sample the K slots of agents `rows` (1-D long) from their current containers."""
        points, valid, index = container_slots(self.xyz, self.block_index[rows], self.block_valid[rows],
                                               self.cur_state[rows], self.floor, self.max_height, self.k, self._gen)
        self._obs["points"][rows], self._obs["valid"][rows], self._obs["point_index"][rows] = points, valid, index

    def _output(self, reward: torch.Tensor | None = None) -> TensorDict:
        a = self.n_agents
        container = torch.cat([self.cur_state[:, :2] - self.anchors, self.cur_state[:, 2:]], dim=1)
        out = {k: v.clone() for k, v in self._obs.items()}
        out.update(container=container, state=self.cur_state.clone(),
                   visit=torch.full((a,), self.visit, dtype=torch.int64),
                   scene_index=torch.full((a,), self.scene_index, dtype=torch.int64),
                   full_resets=torch.full((a,), self.scenes_started, dtype=torch.int64),
                   blocks={k: v.clone() for k, v in self._blocks.items()},
                   done=torch.zeros(a, 1, dtype=torch.bool), terminated=torch.zeros(a, 1, dtype=torch.bool),
                   truncated=torch.zeros(a, 1, dtype=torch.bool))
        if reward is not None:
            out["reward"] = reward
        return TensorDict(out, batch_size=[a])

    def _reset(self, tensordict: TensorDict | None = None, **kwargs) -> TensorDict:
        partial = tensordict is not None and "_reset" in tensordict.keys() and self.scene is not None
        if partial:
            rows = torch.nonzero(tensordict["_reset"].reshape(self.n_agents)).flatten()
        else:
            self._load_scene()
            rows = torch.arange(self.n_agents)
        if len(rows):
            self.cur_state[rows] = self._initial_state(rows)
            self._observe(rows)
        return self._output()

    def propose(self, move: torch.Tensor, size: torch.Tensor) -> torch.Tensor:
        """Containers (A, 3) after actions move (A,), size (A,), before the validity checks."""
        centre = self.cur_state[:, :2] + self.move_step * MOVES[move]
        factor = torch.tensor([1.0, self.ratio, 1.0 / self.ratio])[size]
        radius = (self.cur_state[:, 2] * factor).clamp(self.min_radius, self.max_radius)
        return torch.cat([centre, radius.unsqueeze(1)], dim=1)

    def _step(self, tensordict: TensorDict) -> TensorDict:
        move = tensordict["action", "move"].reshape(self.n_agents).long()
        size = tensordict["action", "size"].reshape(self.n_agents).long()
        proposal = self.propose(move, size)
        in_block = ((proposal[:, :2] - self.anchors) ** 2).sum(1) <= self.block_radius ** 2 + 1e-9
        counts = in_container(self.block_xyz, self.block_valid, proposal, self.floor, self.max_height).sum(1)
        accept = in_block & (counts > self.min_points)
        self.cur_state = torch.where(accept.unsqueeze(1), proposal, self.cur_state)
        self._observe(torch.arange(self.n_agents))
        return self._output(reward=torch.zeros(self.n_agents, 1))

    # --- checkpointing -------------------------------------------------------------------------
    def checkpoint_state(self) -> dict:
        """What a resumed run needs to continue the same scene order and sampling."""
        return {"scenes_started": self.scenes_started, "generator": self._gen.get_state(), "seed": self.seed}

    @staticmethod
    def _first_generator(seed: int) -> torch.Generator:
        return torch.Generator().manual_seed(derive_seed(int(seed), "container-env"))

    @classmethod
    def initial_state(cls, seed: int) -> dict:
        """`checkpoint_state()` of an env built with `seed`, before its first reset."""
        return {"scenes_started": 0, "generator": cls._first_generator(seed).get_state(), "seed": int(seed)}

    def restore_state(self, state: dict) -> None:
        self.seed, self.scenes_started = int(state["seed"]), int(state["scenes_started"])
        self._gen.set_state(state["generator"])
