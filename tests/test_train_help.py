"""`python -m src.train --help` names every experiment and what it is for."""
import pytest

from src.core.config import group_choices
from src.train import main


def test_help_lists_every_experiment_with_its_summary(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    lines = {line.split()[0]: line for line in out.splitlines() if line.startswith("  ") and line.split()}
    for name in group_choices("experiment"):
        assert name in lines and len(lines[name].split()) > 3, f"{name} has no summary in --help"
    assert "default paper" in out and "hours to days" in lines["paper"]
