"""The line each `train` stage prints before it starts."""
import pytest

from src.core.config import load_config
from src.core.run_banner import stage_banner
from src.train import COMMANDS


@pytest.mark.parametrize("stage", sorted(COMMANDS))
def test_every_stage_names_its_experiment_sizes_and_a_rough_time(stage):
    line = stage_banner(load_config(["experiment=paper"]), stage)
    assert line.startswith(f"[{stage}] experiment=paper: ") and " on 2 CPU cores (" in line and "roughly " in line
    assert "\n" not in line


def test_the_paper_data_stage_says_how_big_it_is():
    line = stage_banner(load_config([]), "data")
    assert "7800 objects (6 classes x 1000/100/200), 5200 rooms of 20000 points" in line
    assert "f_G 4000 iterations" in stage_banner(load_config(["experiment=quick"]), "prior")
    assert "the pretrained prior weights/prior_synthetic.pt" in stage_banner(load_config(["experiment=quick"]), "pipeline")


def test_the_rough_times_match_what_was_measured():
    """Quick's stages give back their measured times, and the demo's pipeline (measured 497 s from a
    fresh clone, docs/pipeline.md) and the paper's data stage (about 12 h, as issue 42 found it) come
    out within a factor of two."""
    from src.core.run_banner import QUICK_MEASURED, estimate_seconds

    quick = load_config(["experiment=quick"])
    for stage in ("data", "rl", "seg", "random_masks", "pipeline"):
        assert abs(estimate_seconds(quick, stage, quick) - QUICK_MEASURED[stage][0]) < 1e-6
    assert 497 / 2 < estimate_seconds(load_config(["experiment=demo"]), "pipeline", quick) < 497 * 2
    assert 6 * 3600 < estimate_seconds(load_config([]), "data", quick) < 24 * 3600
    assert "roughly 12.2 h on 2 CPU cores" in stage_banner(load_config([]), "data")
