"""Atomic writes (src/core/atomic.py): outputs get the mode `open()` would give, under the umask,
a replaced file keeps its own, and a killed writer's temporaries are found and removed."""
import os
import stat

import pytest

from src.core.atomic import atomic_path, remove_temporaries, write_text
from src.core.checkpoint import save_checkpoint


@pytest.fixture
def umask():
    """Set the process umask for one test, restored afterwards."""
    before = os.umask(0o022)
    yield lambda mask: os.umask(mask)
    os.umask(before)


def _mode(path):
    return stat.S_IMODE(path.stat().st_mode)


@pytest.mark.parametrize("mask,expected", [(0o022, 0o644), (0o027, 0o640), (0o077, 0o600), (0o002, 0o664)])
def test_new_outputs_respect_the_umask(tmp_path, umask, mask, expected):
    umask(mask)
    write_text(tmp_path / "table.md", "x\n")
    save_checkpoint(tmp_path / "ckpt.pt", {"format": "grabs-test"})
    open(tmp_path / "plain.txt", "w").close()           # what any other tool would write
    assert _mode(tmp_path / "table.md") == _mode(tmp_path / "ckpt.pt") == _mode(tmp_path / "plain.txt") == expected


def test_a_replaced_file_keeps_its_mode(tmp_path, umask):
    umask(0o022)
    target = tmp_path / "config.yaml"
    target.write_text("old\n")
    target.chmod(0o600)                                  # made private by its owner
    write_text(target, "new\n")
    assert target.read_text() == "new\n" and _mode(target) == 0o600


def test_a_killed_writers_temporary_is_found_and_removed(tmp_path):
    (tmp_path / "sub").mkdir()
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(tmp_path / "sub" / "seg.csv", suffix=".csv") as tmp:
            tmp.write_text("half")
            left = tmp
            os.link(tmp, tmp_path / "sub" / f"{tmp.name}.copy")   # what a SIGKILL would have left
            raise KeyboardInterrupt
    assert not left.exists() and not (tmp_path / "sub" / "seg.csv").exists()   # an interrupt cleans up itself
    (tmp_path / ".lock").write_text("")
    (tmp_path / "kept.csv").write_text("")
    assert [p.name for p in remove_temporaries(tmp_path, recursive=True)] == [f"{left.name}.copy"]
    assert sorted(p.name for p in tmp_path.rglob("*")) == [".lock", "kept.csv", "sub"]
