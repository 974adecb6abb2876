"""A checkpoint cannot run code: every entry point that reads one refuses a pickle that would.

Each case hands an entry point a `.pt` whose pickle, when loaded as a full pickle, runs code that
writes a marker file. The entry point must stop with one `error:` line and exit 2, and the marker
must never appear.
"""
import builtins
import io
import lzma
from pathlib import Path

import pytest
import torch

from src.core.checkpoint import load_checkpoint
from src.core.errors import GrabsError
from src.evaluate import main as evaluate_main
from src.segment import main as segment_main
from src.train import main as train_main
from tests.conftest import one_line_error

ROOT = Path(__file__).resolve().parents[1]


class _Payload:
    """Unpickles by calling `exec(code)`: what a malicious checkpoint does."""

    def __init__(self, code: str):
        self.code = code

    def __reduce__(self):
        return builtins.exec, (self.code,)


def _malicious(path, marker, fmt):
    """A checkpoint of the right `format` whose pickle writes `marker` when it is loaded."""
    code = f"open({str(marker)!r}, 'w').write('ran')"
    torch.save({"format": fmt, "model": {}, "seed": 0, "hook": _Payload(code)}, path)
    return path


def test_the_payload_runs_code_when_loaded_as_a_full_pickle(tmp_path):
    """The test's payload is live: an unrestricted load writes the marker."""
    marker = tmp_path / "ran"
    torch.load(_malicious(tmp_path / "evil.pt", marker, "grabs-seg"), weights_only=False)
    assert marker.read_text() == "ran"


def test_load_checkpoint_refuses_it_naming_the_global(tmp_path):
    marker = tmp_path / "ran"
    path = _malicious(tmp_path / "evil.pt", marker, "grabs-seg")
    with pytest.raises(GrabsError, match=r"evil.pt: refused: the checkpoint holds code or objects \(builtins.exec\)"):
        load_checkpoint(path, "grabs-seg")
    assert not marker.exists()


@pytest.mark.parametrize("fmt,argv", [
    ("grabs-seg", lambda ckpt, tmp, cache: (segment_main, [str(tmp / "room.npz"), "--ckpt", str(ckpt), "--out", str(tmp / "o")])),
    ("grabs-seg", lambda ckpt, tmp, cache: (evaluate_main, ["seg", str(ckpt), "--no-progress"])),
    ("grabs-prior", lambda ckpt, tmp, cache: (evaluate_main, ["prior", str(ckpt), "--no-progress"])),
    ("grabs-prior", lambda ckpt, tmp, cache: (train_main, ["rl", "experiment=smoke", f"run.root={tmp / 'runs'}",
                                                    f"data.cache_dir={cache}", f"rl.prior_checkpoint={ckpt}"])),
], ids=["segment", "evaluate-seg", "evaluate-prior", "train-rl-prior"])
def test_entry_points_refuse_it(smoke_rooms_cache, tmp_path, capsys, fmt, argv):
    marker = tmp_path / "ran"
    ckpt = _malicious(tmp_path / "evil.pt", marker, fmt)
    main, args = argv(ckpt, tmp_path, smoke_rooms_cache)
    assert "refused" in one_line_error(main, args, capsys)
    assert not marker.exists()


def test_a_planted_resume_checkpoint_is_refused(smoke_rooms_cache, tmp_path, capsys):
    """A `seg_last.pt` dropped into a run folder is read by resume: it too is refused."""
    marker = tmp_path / "ran"
    ckpts = tmp_path / "runs" / "r" / "checkpoints"
    ckpts.mkdir(parents=True)
    _malicious(ckpts / "seg_last.pt", marker, "grabs-seg-state")
    args = ["seg", "experiment=smoke", "seg.targets=gt", f"data.cache_dir={smoke_rooms_cache}",
            f"run.root={tmp_path / 'runs'}", "run.name=r"]
    assert "seg_last.pt: refused" in one_line_error(train_main, args, capsys)
    assert not marker.exists()


SHIPPED = sorted(p for d in (ROOT / "weights", ROOT / "tests" / "fixtures") for p in d.glob("*.pt"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_every_shipped_checkpoint_loads_weights_only(path):
    payload = load_checkpoint(path)
    assert str(payload["format"]).startswith("grabs-")


def test_the_compressed_training_state_loads_weights_only():
    with lzma.open(ROOT / "weights" / "prior_synthetic.generative.pt.xz") as fh:
        payload = torch.load(io.BytesIO(fh.read()), map_location="cpu", weights_only=True)
    assert payload["format"] == "grabs-prior-stage" and payload["stage"] == "generative"


def test_a_plain_pickle_is_refused_in_one_line_without_warnings(tmp_path):
    """A `pickle.dump` file (here one that would run code) is refused as not weights-only, and torch's
    warning about its pickle protocol is not printed."""
    import pickle
    import warnings

    marker = tmp_path / "ran"
    with open(tmp_path / "plain.pt", "wb") as fh:
        pickle.dump({"format": "grabs-seg", "hook": _Payload(f"open({str(marker)!r}, 'w')")}, fh)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(GrabsError) as info:
            load_checkpoint(tmp_path / "plain.pt", "grabs-seg")
    assert str(info.value) == f"{tmp_path / 'plain.pt'}: refused: not a weights-only checkpoint (a plain pickle, not a torch.save file)"
    assert [str(w.message) for w in caught] == [] and not marker.exists()
