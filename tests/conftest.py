import os

import numpy as np
import pytest

os.environ.setdefault("WANDB_MODE", "disabled")


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture
def smoke_cfg():
    from src.core.config import load_config

    return load_config(["experiment=smoke"])


@pytest.fixture(scope="module")
def tiny_seg_bundle(tmp_path_factory):
    """An untrained smoke-size segmentation bundle (it predicts a few large masks), seed 0."""
    import torch

    from segmentation.build import build_model
    from segmentation.bundle import write_seg_bundle
    from src.core.config import load_config

    cfg = load_config(["experiment=smoke"])
    torch.manual_seed(0)
    return write_seg_bundle(tmp_path_factory.mktemp("tiny_seg") / "seg.pt", cfg, build_model(cfg.seg, cfg.data), "gt")


@pytest.fixture(scope="module")
def smoke_rooms_cache(tmp_path_factory):
    """A private data cache holding the smoke-size synthetic rooms of the train and test splits."""
    from src.core.config import load_config
    from src.data.generate import generate_rooms
    from src.data.rooms import synthetic_rooms_dir

    cache = str(tmp_path_factory.mktemp("cache"))
    cfg = load_config(["experiment=smoke", f"data.cache_dir={cache}"])
    for split in ("train", "test"):
        generate_rooms(cfg.data, 0, split, int(cfg.data.scenes[split]), synthetic_rooms_dir(cfg.data, 0), progress=False)
    return cache


# A child that runs `python -m src.train ARGS` with THREADS torch threads and kills itself with
# SIGKILL inside the checkpoint write whose payload has `format` FORMAT and KEY == VALUE: the
# temporary is written, the rename has not happened (and the log row of that step, written
# before the save, is there).
_KILLED_INSIDE_SAVE = """
import os, signal, sys
import torch
fmt, key, value = sys.argv[1], sys.argv[2], int(sys.argv[3])
torch.set_num_threads(int(sys.argv[4]))
_save = torch.save
def save(obj, f, *args, **kwargs):
    _save(obj, f, *args, **kwargs)
    if isinstance(obj, dict) and obj.get("format") == fmt and obj.get(key) == value:
        os.kill(os.getpid(), signal.SIGKILL)
torch.save = save
from src.train import main
main(sys.argv[5:])
"""


@pytest.fixture
def kill_inside_save(tmp_path):
    """`kill_inside_save(format, key, value, train_args)`: run `src.train` in a child killed inside that
    checkpoint write. The child has this process's torch threads (a test module may have set them),
    so its sums equal an in-process run's."""
    import signal
    import subprocess
    import sys

    import torch

    def run(fmt: str, key: str, value: int, argv: list[str]) -> None:
        with open(tmp_path / "child.err", "w") as err:
            proc = subprocess.run([sys.executable, "-c", _KILLED_INSIDE_SAVE, fmt, key, str(value),
                                   str(torch.get_num_threads()), *argv],
                                  stdout=subprocess.DEVNULL, stderr=err, timeout=600)
        assert proc.returncode == -signal.SIGKILL, (tmp_path / "child.err").read_text()[-2000:]
    return run


@pytest.fixture
def train_cli(capsys):
    """`train_cli(argv)`: `python -m src.train ARGV` in this process -> (exit status, stdout, stderr)."""
    from src.core.errors import run_cli
    from src.train import main

    def run(argv: list[str]) -> tuple[int, str, str]:
        with pytest.raises(SystemExit) as stop:
            run_cli(main, argv)
        out = capsys.readouterr()
        return stop.value.code, out.out, out.err
    return run


def csv_rows(path, skip=("scenes_per_second", "seconds")):
    """A run log's rows without its timing columns (they differ between any two runs)."""
    import csv

    with open(path, newline="") as fh:
        return [{k: v for k, v in row.items() if k not in skip} for row in csv.DictReader(fh)]


def temporaries(folder):
    """Files an interrupted atomic write leaves (`.<name>.tmp-*`), anywhere below `folder`."""
    return [p for p in folder.rglob(".*.tmp-*") if p.is_file()]


def one_line_error(main, argv, capsys) -> str:
    """Run an entry point as its CLI does (`run_cli`): it must exit 2 with one `error:` line, returned."""
    from src.core.errors import run_cli

    with pytest.raises(SystemExit) as stop:
        run_cli(main, argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1 and err.startswith("error: "), err
    return err.strip()
