"""Runs cannot mix: one process per run folder, a resumed run keeps its config, and a kill during a
checkpoint write leaves logs equal to an uninterrupted run's, row for row, and no temporaries
(the RL stage's kill: tests/rl/test_rl_training.py)."""
import subprocess
import sys

from omegaconf import OmegaConf

from src.core.config import load_config
from src.stages.seg import SegTrainer
from tests.conftest import csv_rows, temporaries


def _seg_args(root, cache, name, *extra):
    return ["seg", "experiment=smoke", "seg.targets=gt", f"data.cache_dir={cache}", f"run.root={root}",
            f"run.name={name}", *extra]


def test_a_kill_inside_the_seg_checkpoint_write(smoke_rooms_cache, tmp_path, kill_inside_save, train_cli):
    root = tmp_path / "runs"
    kill_inside_save("grabs-seg-state", "epoch", 2, _seg_args(root, smoke_rooms_cache, "killed"))   # smoke: 2 epochs
    killed = root / "killed"
    assert temporaries(killed)                                            # the write was cut short ...
    assert [r["step"] for r in csv_rows(killed / "seg.csv")] == ["1", "2"]   # ... after epoch 2 was logged
    assert train_cli(_seg_args(root, smoke_rooms_cache, "killed"))[0] == 0
    assert train_cli(_seg_args(root, smoke_rooms_cache, "straight"))[0] == 0
    assert csv_rows(killed / "seg.csv") == csv_rows(root / "straight" / "seg.csv")
    assert [r["step"] for r in csv_rows(killed / "seg.csv")] == ["1", "2"]
    assert csv_rows(killed / "seg_test.csv") == csv_rows(root / "straight" / "seg_test.csv")
    assert not temporaries(killed)


def test_one_process_per_run_folder(smoke_rooms_cache, tmp_path, train_cli):
    """A second `train` with the run.name of one that is running is refused; its folder is untouched."""
    run_dir = tmp_path / "runs" / "r"
    holder = subprocess.Popen([sys.executable, "-c", "import sys; from src.core.folder_lock import FolderLock; "
                               f"lock = FolderLock({str(run_dir)!r}, 'run folder'); print('held', flush=True); "
                               "sys.stdin.read()"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        code, _, err = train_cli(_seg_args(tmp_path / "runs", smoke_rooms_cache, "r", "seg.epochs=1"))
    finally:
        holder.stdin.close()
        holder.wait(timeout=60)
    assert code == 2 and err == f"error: {run_dir}: another process has this run folder open\n"
    assert sorted(p.name for p in run_dir.iterdir()) == [".lock"]


def _trained(root, cache, *extra, name="c"):
    """`train seg` in this process without its evaluation (the trainer does the config checks)."""
    return SegTrainer(load_config(_seg_args(root, cache, name, *extra)[1:]), root / name).train()


def test_a_resumed_run_keeps_its_config(smoke_rooms_cache, tmp_path, train_cli):
    root, run_dir = tmp_path / "runs", tmp_path / "runs" / "c"
    _trained(root, smoke_rooms_cache, "seg.epochs=1")
    log = (run_dir / "seg.csv").read_text()
    code, _, err = train_cli(_seg_args(root, smoke_rooms_cache, "c", "seg.epochs=1", "seg.lr=0.5", "seg.grad_clip=2"))
    assert code == 2 and err.count("\n") == 1
    assert "resuming with another config: seg.grad_clip (1.0 -> 2), seg.lr (0.0001 -> 0.5)" in err
    assert "run.allow_config_change=true" in err
    assert OmegaConf.load(run_dir / "config.yaml").seg.lr == 1e-4 and (run_dir / "seg.csv").read_text() == log
    # a longer budget continues the same run, and where it reports may change
    assert _trained(root, smoke_rooms_cache, "seg.epochs=2", "run.progress=true")["resumed_from_epoch"] == 1
    # an explicit override resumes with the new value and keeps the earlier config beside it
    _trained(root, smoke_rooms_cache, "seg.epochs=3", "seg.lr=0.5", "run.allow_config_change=true")
    assert [r["step"] for r in csv_rows(run_dir / "seg.csv")] == ["1", "2", "3"]
    assert OmegaConf.load(run_dir / "config.yaml").seg.lr == 0.5
    assert OmegaConf.load(run_dir / "config.1.yaml").seg.lr == 1e-4


def test_a_run_that_fails_at_once_writes_no_config(smoke_rooms_cache, tmp_path, train_cli):
    root = tmp_path / "runs"
    code, _, err = train_cli(["seg", "experiment=smoke", f"data.cache_dir={smoke_rooms_cache}", f"run.root={root}",
                              "run.name=f"])                      # seg.targets=pseudo without a pseudo-mask store
    assert code == 2 and "seg.pseudo_masks" in err
    assert not (root / "f" / "config.yaml").exists()
    # so the corrected command is a new start, not a resume with another config
    assert _trained(root, smoke_rooms_cache, "seg.epochs=1", name="f")["resumed_from_epoch"] == 0
    assert OmegaConf.load(root / "f" / "config.yaml").seg.targets == "gt"


def test_a_run_root_or_name_that_is_a_file_is_one_line(tmp_path, train_cli):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    code, _, err = train_cli(["seg", "experiment=smoke", f"run.root={a_file}"])
    assert code == 2 and err == f"error: run.root {a_file}: exists and is not a folder\n"
    code, _, err = train_cli(["seg", "experiment=smoke", f"run.root={tmp_path}", "run.name=a_file/r"])
    assert code == 2 and err == f"error: run.name {a_file / 'r'}: {a_file} is a file, not a folder\n"
    assert a_file.read_text() == "x"
