"""CI smoke rollouts of `python -m src.train rl`: every policy, the buffer, resume after a kill."""

import pytest
import torch

from src.core.config import load_config
from src.core.device import CPU
from src.data.generate import generate_rooms
from src.data.rooms import synthetic_rooms_dir
from src.core.errors import GrabsError
from src.masks.buffer import FIELDS, PseudoMaskBuffer
from src.masks.store import PseudoMaskStore
from src.rl.trainer import RLTrainer
from tests.conftest import csv_rows, temporaries

# a lenient oracle, so that smoke-size rollouts find objects
ORACLE = ["prior=oracle", "prior.oracle.coverage=0.5", "prior.oracle.purity=0.0"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    cache = str(tmp_path_factory.mktemp("cache"))
    cfg = load_config(["experiment=smoke", f"data.cache_dir={cache}"])
    generate_rooms(cfg.data, 0, "train", int(cfg.data.scenes.train), synthetic_rooms_dir(cfg.data, 0), progress=False)
    return cache


def _cfg(tmp_path, cache, *extra):
    return load_config(["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "run.name=r",
                        *ORACLE, *extra])


@pytest.mark.parametrize("kind", ["transformer", "pointnet", "random"])
def test_smoke_rollout_update_and_buffer(kind, cache, tmp_path):
    cfg = _cfg(tmp_path, cache, f"policy={kind}")
    trainer = RLTrainer(cfg, tmp_path / "r")
    before = {k: v.clone() for k, v in trainer.actor.state_dict().items()}
    backbone_before = [p.clone() for p in trainer.backbone.parameters()]
    summary = trainer.train()
    assert summary["iterations"] == 2 and summary["buffer_masks"] > 0
    after = trainer.actor.state_dict()
    if kind == "random":
        assert not any(p.requires_grad for p in trainer.actor.parameters())
    else:
        assert any(not torch.equal(before[k], after[k]) for k in before)                    # PPO changed the policy
        assert any(not torch.equal(a, b) for a, b in zip(backbone_before, trainer.backbone.parameters()))
    trainer.buffer.close()
    # the masks survive a reload, and `train seg` can read the merged store
    reopened = PseudoMaskBuffer.open(tmp_path / "r" / "pseudo_masks")
    assert reopened.n_masks() == summary["buffer_masks"] and len(reopened) >= reopened.n_masks()
    store = PseudoMaskStore(tmp_path / "r" / "pseudo_masks")
    masks, scores = store.load(store.scene_ids()[0])
    assert masks.any(1).all() and (scores > 0).all()
    reopened.close()
    lines = (tmp_path / "r" / "rl.csv").read_text().splitlines()
    assert len(lines) == 3 and "success_rate" in lines[0] and "gt_precision" in lines[0] and "buffer_masks" in lines[0]


def test_joint_training_writes_a_segmentation_bundle(cache, tmp_path):
    cfg = _cfg(tmp_path, cache, "rl.joint=true")
    trainer = RLTrainer(cfg, tmp_path / "r")
    head_before = [p.clone() for p in trainer.joint.model.head.parameters()]
    assert trainer.joint.model.backbone is trainer.backbone        # one backbone for both branches
    summary = trainer.train()
    assert (tmp_path / "r" / "checkpoints" / "seg.pt").is_file() and "seg_checkpoint" in summary
    assert any(not torch.equal(a, b) for a, b in zip(head_before, trainer.joint.model.head.parameters()))


@pytest.mark.slow
def test_a_kill_inside_the_checkpoint_write_resumes_like_an_uninterrupted_run(cache, tmp_path, kill_inside_save,
                                                                              train_cli):
    """SIGKILL inside iteration 2's checkpoint write (its buffer flush and log row done, the rename
    not): the resumed run rolls the buffer back to the checkpoint and logs each iteration once, so
    log and buffer equal an uninterrupted run's, and no temporary is left."""
    args = lambda name: ["rl", *_cfg_args(tmp_path, cache), f"run.name={name}"]  # noqa: E731 (smoke: 2 iterations)
    kill_inside_save("grabs-rl-checkpoint-v1", "iteration", 2, args("killed"))
    killed = tmp_path / "killed"
    state = torch.load(killed / "checkpoints" / "rl_last.pt", weights_only=True)
    buf = PseudoMaskBuffer.open(killed / "pseudo_masks")
    flushed = buf.total
    buf.close()
    assert int(state["iteration"]) == 1 and flushed >= int(state["buffer_total"]) and temporaries(killed)
    assert [r["step"] for r in csv_rows(killed / "rl.csv")] == ["1", "2"]
    code, out, err = train_cli(args("killed"))
    assert code == 0, err[-2000:]
    assert f"resumed from {killed / 'checkpoints' / 'rl_last.pt'} at iteration 1" in out
    assert train_cli(args("straight"))[0] == 0
    assert csv_rows(killed / "rl.csv") == csv_rows(tmp_path / "straight" / "rl.csv")
    assert [r["step"] for r in csv_rows(killed / "rl.csv")] == ["1", "2"]
    buffers = [PseudoMaskBuffer.open(tmp_path / d / "pseudo_masks") for d in ("killed", "straight")]
    (a, b), total = [buf.entries() for buf in buffers], {buf.total for buf in buffers}
    assert len(total) == 1 and all(torch.equal(a[k], b[k]) for k in FIELDS)
    for buf in buffers:
        buf.close()
    assert not temporaries(killed)


def _cfg_args(tmp_path, cache):
    return ["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}", "run.name=r", *ORACLE]


def test_a_real_prior_needs_its_checkpoint(cache, tmp_path):
    with pytest.raises(GrabsError, match="needs a trained prior"):
        RLTrainer(load_config(["experiment=smoke", f"data.cache_dir={cache}", f"run.root={tmp_path}"]), tmp_path / "x")


def test_amp_changes_nothing_on_the_cpu(cache, tmp_path):
    """device=cpu: networks, PPO and GAE on the CPU; `amp` (and its fp16 loss scaler) is a no-op
    there, so a seed gives the same policy after an iteration with or without it."""
    states = []
    for amp in ("off", "fp16"):
        cfg = _cfg(tmp_path / amp, cache, "rl.iterations=1", f"amp={amp}")
        trainer = RLTrainer(cfg, tmp_path / amp / "r")
        assert trainer.device == CPU and trainer.amp == amp and not trainer.scaler.is_enabled()
        assert all(p.device == CPU for p in trainer.loss.parameters())
        trainer.train()
        states.append(trainer.actor.state_dict())
    assert states[0].keys() == states[1].keys()
    assert all(torch.equal(states[0][k], states[1][k]) for k in states[0])


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message of a machine without CUDA")
def test_device_cuda_without_a_gpu_is_a_one_line_error(cache, tmp_path):
    with pytest.raises(GrabsError, match="no CUDA GPU"):
        RLTrainer(_cfg(tmp_path, cache, "device=cuda"), tmp_path / "r")


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
@pytest.mark.parametrize("amp", ["off", "bf16"])
def test_one_iteration_on_cuda(amp, cache, tmp_path):
    """device=cuda: the networks live on the GPU, the env stays on the CPU and receives the
    policy's actions there; PPO updates the policy on the GPU."""
    cfg = _cfg(tmp_path, cache, "device=cuda", "rl.iterations=1", f"amp={amp}")
    trainer = RLTrainer(cfg, tmp_path / "r")
    assert all(p.device.type == "cuda" for p in trainer.actor.parameters())
    assert all(p.device.type == "cuda" for p in trainer.backbone.parameters())
    seen = []
    step = trainer.env.base_env._step

    def recording_step(td):
        seen.append((td["action", "move"].clone(), td["action", "size"].clone()))
        return step(td)

    trainer.env.base_env._step = recording_step
    before = {k: v.clone() for k, v in trainer.actor.state_dict().items()}
    rollout = trainer.collect()
    assert len(seen) == int(cfg.rl.max_steps)
    assert all(m.device == CPU and s.device == CPU for m, s in seen)
    assert torch.equal(torch.stack([m for m, _ in seen], 1), rollout["action", "move"])
    assert torch.equal(torch.stack([s for _, s in seen], 1), rollout["action", "size"])
    assert rollout["next", "state"].device == CPU
    assert trainer.encoder.scene.device.type == "cuda"
    losses = trainer.update(rollout)
    assert all(torch.isfinite(torch.tensor(v)) for k, v in losses.items() if k.startswith("loss"))
    after = trainer.actor.state_dict()
    assert all(v.device.type == "cuda" for v in after.values())
    assert any(not torch.equal(before[k], after[k]) for k in before)
    trainer.buffer.close()
