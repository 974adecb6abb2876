"""The run's scalars reach the mirror `logger` picks, through torchrl's loggers, beside the CSV
record: wandb's offline files and TensorBoard's event files hold the logged values at their steps."""
import importlib.util
from pathlib import Path

import pytest

from src.core.config import load_config
from src.core.errors import GrabsError
from src.core.run_logger import RunLogger
from src.train import main as train_main
from tests.conftest import one_line_error


def _events(folder: Path) -> dict[str, list[tuple[int, float]]]:
    """TensorBoard's scalars under `folder`: tag -> [(step, value)]."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(folder))
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


@pytest.mark.skipif(importlib.util.find_spec("tensorboard") is None, reason="tensorboard not installed")
def test_tensorboard_mirror_holds_the_scalars_at_their_steps(tmp_path):
    cfg = load_config(["experiment=smoke", "logger=tensorboard"])
    log = RunLogger.for_run(tmp_path / "run", cfg)
    log.log("train", 0, loss=1.5, note="text is kept in the CSV only")
    log.log("train", 4, loss=0.5)
    log.log("val", 4, ap=0.25)
    log.close()
    assert (tmp_path / "run" / "train.csv").read_text().splitlines() == [
        "step,loss,note", "0,1.5,text is kept in the CSV only", "4,0.5,"]
    events = _events(tmp_path / "run" / "tensorboard")
    assert events["train/loss"] == [(0, 1.5), (4, 0.5)] and events["val/ap"] == [(4, 0.25)]


def test_wandb_mirror_runs_offline_under_the_run(tmp_path, monkeypatch):
    monkeypatch.delenv("WANDB_MODE", raising=False)
    cfg = load_config(["experiment=smoke", "logger=wandb", "run.wandb=offline"])
    log = RunLogger.for_run(tmp_path / "run", cfg)
    log.log("train", 0, loss=1.5)
    log.log("train", 3, loss=0.5)
    log.close()
    runs = list((tmp_path / "run" / "wandb").glob("offline-run-*"))          # nothing sent: an offline run
    assert len(runs) == 1
    record = b"".join(p.read_bytes() for p in runs[0].glob("*.wandb"))    # wandb's binary record of the run
    assert b"train/loss" in record and b"train/step" in record


def test_csv_logger_writes_no_mirror(tmp_path):
    log = RunLogger.for_run(tmp_path / "run", load_config(["experiment=smoke", "logger=csv"]))
    log.log("train", 0, loss=1.0)
    log.close()
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["train.csv"]


def test_a_missing_mirror_package_is_one_line(tmp_path, monkeypatch, capsys):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "tensorboard" else real(name, *a))
    with pytest.raises(GrabsError, match="^logger=tensorboard needs the tensorboard package: pip install tensorboard$"):
        RunLogger(tmp_path / "run", kind="tensorboard")
    err = one_line_error(train_main, ["data", "experiment=smoke", f"run.root={tmp_path / 'runs'}", "logger=tensorboard"], capsys)
    assert err == "error: logger=tensorboard needs the tensorboard package: pip install tensorboard"
