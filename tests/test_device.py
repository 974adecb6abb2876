"""`device` and `amp` (src/core/device.py): every stage puts its networks and their inputs where the
config says, nothing names a device outside the helper, and a bad value is a one-line error."""
import re
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import torch

from src.core.config import load_config
from src.core.device import autocast, precision, resolve_device
from src.core.errors import GrabsError

ROOT = Path(__file__).resolve().parent.parent
CODE = ("priors", "envs", "policies", "segmentation", "src", "benchmarks")
HELPER = ROOT / "src" / "core" / "device.py"
DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def test_no_stage_code_names_a_device_outside_the_helper():
    pattern = re.compile(r"""\.cuda\(|["']cpu["']""")
    offenders = []
    for folder in CODE:
        for path in sorted((ROOT / folder).rglob("*.py")):
            if path == HELPER:
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if pattern.search(line.split("#")[0]):
                    offenders.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not offenders, "hard-coded devices (use src.core.device):\n" + "\n".join(offenders)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_a_gpu_is_a_one_line_error():
    with pytest.raises(GrabsError, match="device='cuda'.*no CUDA GPU"):
        resolve_device("cuda")


def test_bad_device_and_precision_values_are_errors():
    for bad in ("tpu", "gpu0", "mps"):
        with pytest.raises(GrabsError, match="device="):
            resolve_device(bad)
    with pytest.raises(GrabsError, match="amp='fp8'"):
        precision("fp8")
    assert precision(False) == precision("off") == "off" and precision("bf16") == "bf16"  # YAML's bare off is false
    assert resolve_device("cpu") == torch.device("cpu")
    with autocast(torch.device("cpu"), "bf16"):                 # mixed precision is CUDA only: CPU runs fp32
        assert (torch.ones(2, 2) @ torch.ones(2, 2)).dtype == torch.float32


@contextmanager
def placement_check(device: torch.device):
    """While active: every network that runs must have been placed with `.to(device)` (so a stage that
    ignores `device` fails even on a CPU-only machine), and its parameters, buffers and tensor inputs
    must live on `device`. Yields the list of (module class) that ran."""
    original_to = torch.nn.Module.to
    ran, problems = [], []

    def tagging_to(self, *args, **kwargs):
        out = original_to(self, *args, **kwargs)
        target = torch._C._nn._parse_to(*args, **kwargs)[0]
        if target is not None:
            for m in self.modules():
                m._grabs_placed_on = torch.device(target)
        return out

    def check(module, args):
        own = [*module.parameters(recurse=False), *module.buffers(recurse=False)]
        if not own:
            return
        name = type(module).__name__
        ran.append(name)
        placed = getattr(module, "_grabs_placed_on", None)
        # torchrl's losses and value estimators are built on the placed actor and critic (their
        # `device=` argument): their own tensors are checked, the placement is the networks'
        derived = type(module).__module__.startswith("torchrl.objectives")
        if not derived and (placed is None or placed.type != device.type):
            problems.append(f"{name} was not placed on {device} (placed: {placed})")
        problems.extend(f"{name} holds a tensor on {t.device}" for t in own if t.device.type != device.type)
        tensors = [a for a in args if isinstance(a, torch.Tensor)] + [t for a in args if isinstance(a, (list, tuple))
                                                                     for t in a if isinstance(t, torch.Tensor)]
        problems.extend(f"{name} got an input on {t.device}" for t in tensors if t.device.type != device.type)

    torch.nn.Module.to = tagging_to
    handle = torch.nn.modules.module.register_module_forward_pre_hook(check)
    try:
        yield ran
    finally:
        handle.remove()
        torch.nn.Module.to = original_to
    assert not problems, "\n".join(sorted(set(problems))[:20])


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return str(tmp_path_factory.mktemp("cache"))


@pytest.mark.parametrize("name", DEVICES)
def test_prior_training_and_its_verdicts_run_on_the_configured_device(name, tmp_path, cache):
    from priors.bundle import load_prior_bundle
    from priors.objectness import ObjectnessJudge
    from priors.verdict_settings import VerdictSettings
    from src.stages.prior import train_prior

    device = resolve_device(name)
    cfg = load_config(["experiment=smoke", "prior=diffusion", f"device={name}", f"data.cache_dir={cache}",
                       f"run.root={tmp_path}", "run.name=r", "prior.validation.every=1",
                       "prior.validation.objects_per_class=1", "prior.validation.non_objects_per_kind=1"])
    with placement_check(device) as ran:
        train_prior(cfg, tmp_path / "r")                       # f_R, f_G (with validation), diffusion
        bundle = load_prior_bundle(tmp_path / "r", device)
        judge = ObjectnessJudge(bundle["orientation"], bundle["shape_prior"], VerdictSettings.from_bundle(bundle),
                                bundle["diffusion"])
        verdict = judge(np.random.default_rng(0).normal(size=(128, 3)).astype(np.float32) * 0.3)
    assert {"OrientationNet", "ShapePrior", "LatentDiffusion"} & set(ran) or len(ran) > 10
    assert np.isfinite(verdict.chamfer) or verdict.chamfer == float("inf")
    on_cpu = load_prior_bundle(tmp_path / "r")                 # a bundle loads onto any device
    assert all(p.device.type == "cpu" for p in on_cpu["shape_prior"].parameters())


@pytest.mark.parametrize("name", DEVICES)
def test_stage2_and_segmentation_run_on_the_configured_device(name, tmp_path, smoke_rooms_cache):
    from segmentation.bundle import load_seg_bundle
    from src.rl.trainer import RLTrainer
    from src.stages.seg import train_seg

    device = resolve_device(name)
    args = ["experiment=smoke", f"device={name}", f"data.cache_dir={smoke_rooms_cache}", f"run.root={tmp_path}",
            "prior=oracle", "prior.oracle.coverage=0.5", "prior.oracle.purity=0.0"]
    cfg = load_config(args + ["run.name=rl", "rl.iterations=1", "rl.joint=true"])
    with placement_check(device) as ran:
        RLTrainer(cfg, tmp_path / "rl").train()                # rollout, PPO update, joint segmentation step
        train_seg(load_config(args + ["run.name=seg", "seg.targets=gt", "seg.epochs=1"]), tmp_path / "seg")
        model, _ = load_seg_bundle(tmp_path / "seg", device)
        masks, scores = model.segment(torch.rand(500, 3, device=device) * 2)
    assert masks.device.type == device.type and len(ran) > 10
