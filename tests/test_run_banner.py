"""The line each `train` stage prints before it starts."""
import pytest

from src.core.config import load_config
from src.core.run_banner import stage_banner
from src.train import COMMANDS


@pytest.mark.parametrize("stage", sorted(COMMANDS))
def test_every_stage_names_its_experiment_sizes_and_a_measured_scale(stage):
    line = stage_banner(load_config(["experiment=paper"]), stage)
    assert line.startswith(f"[{stage}] experiment=paper: ") and "for scale, on 2 CPU cores" in line
    assert "\n" not in line


def test_the_paper_data_stage_says_how_big_it_is():
    line = stage_banner(load_config([]), "data")
    assert "7800 objects (6 classes x 1000/100/200), 5200 rooms of 20000 points" in line
    assert "f_G 4000 iterations" in stage_banner(load_config(["experiment=quick"]), "prior")
    assert "the pretrained prior weights/prior_synthetic.pt" in stage_banner(load_config(["experiment=quick"]), "pipeline")
