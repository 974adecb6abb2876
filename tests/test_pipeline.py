"""The end-to-end pipeline at smoke size: every stage, every row, resume by skipping finished stages."""
import json
import subprocess
import sys

import pytest

from src.core.config import load_config
from src.evaluation.metrics import METRIC_COLUMNS
from src.data.generate import generate_rooms
from src.data.rooms import synthetic_rooms_dir

ROWS = ["GrabS (ours)", "GrabS, paper reward only", "EFEM-style search", "HDBSCAN", "Random containers (ablation 3)",
        "Discovery branch only (ablation 4)", "Supervised upper bound (GT masks)"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    cache = str(tmp_path_factory.mktemp("cache"))
    cfg = load_config(["experiment=smoke", f"data.cache_dir={cache}"])
    for split in ("train", "val", "test"):
        generate_rooms(cfg.data, 0, split, int(cfg.data.scenes[split]), synthetic_rooms_dir(cfg.data, 0), progress=False)
    return cache


def _run(tmp_path, cache, *extra):
    args = [sys.executable, "-m", "src.train", "pipeline", "experiment=smoke", f"data.cache_dir={cache}",
            f"run.root={tmp_path / 'runs'}", f"run.results={tmp_path / 'results'}", *extra]
    return subprocess.run(args, capture_output=True, text=True, timeout=600, env={"OMP_NUM_THREADS": "1",
                                                                                  "PATH": "/usr/bin:/bin"})


@pytest.mark.slow
def test_pipeline_writes_every_row_and_resumes(cache, tmp_path):
    # the oracle prior (diagnostic) with lenient verdicts, so smoke-size agents find masks; one of our
    # reward options on (so the paper-reward row is run), random containers with the agent's budget
    extra = ["prior=oracle", "prior.oracle.coverage=0.5", "prior.oracle.purity=0.0", "rl.reward.min_height=0.01",
             "baselines.random_containers.mode=random_policy", "seg.network_seeds=2"]
    first = _run(tmp_path, cache, *extra)
    assert first.returncode == 0, first.stderr[-3000:]
    out = tmp_path / "results" / "smoke"
    table = json.loads((out / "table.json").read_text())
    assert sorted(table["rows"]) == sorted(ROWS)
    for row in table["rows"].values():
        assert 0.0 <= row["AP"] <= row["AP25"] <= 1.0 or row["AP"] != row["AP"]
    seg_rows = ("seg", "seg_random", "seg_gt", "seg_paper")
    assert set(table["timings_seconds"]) >= {"data", "rl", "random", "rl_paper", "eval", *seg_rows,
                                             *(f"{s}_s1" for s in seg_rows)}
    grabs = table["rows"]["GrabS (ours)"]            # two networks on the same masks, the row their mean
    assert set(grabs["per_network_seed"]) == {"0", "1"}
    assert grabs["AP50"] == pytest.approx(sum(m["AP50"] for m in grabs["per_network_seed"].values()) / 2)
    assert "per_network_seed" not in table["rows"]["HDBSCAN"]
    assert "the paper-reward row turns off: rl.reward.min_height" in first.stdout
    runs = tmp_path / "runs" / "pipeline-smoke"
    for stage in ("rl", "random", "rl_paper"):      # the same rooms, as many of them: the same verdict budget
        assert (runs / stage / "rl.csv").read_text().count("\n") == 1 + 2
    assert table["verdict_budget"]["agent"] == table["verdict_budget"]["random_containers"] == {
        "rooms": 2, "verdicts_per_room": 4 * 8}
    md = (out / "table.md").read_text()
    positions = [md.index(f"| {row} |") for row in ROWS]
    assert positions == sorted(positions)                     # the table keeps the paper's row order
    assert "ORACLE PRIOR" in md and "| HDBSCAN |" in md and (out / "table.csv").read_text().count("\n") == 8
    assert "random containers (`baselines.random_containers.mode=random_policy`) 32 verdicts in each of 2" in md
    assert "the mean over 2 network seeds (`seg.network_seeds`)" in md
    assert (tmp_path / "runs" / "pipeline-smoke" / "rl" / "pseudo_masks" / "format.json").exists()
    assert list((out / "pictures").rglob("*.png"))
    buffers = json.loads((out / "buffers.json").read_text())
    assert set(buffers) == {"agent", "agent, paper reward", "random containers"} and (out / "buffers.png").exists()
    second = _run(tmp_path, cache, *extra)
    assert second.returncode == 0 and second.stdout.count("already done") == 13
    assert json.loads((out / "table.json").read_text())["rows"] == table["rows"]
    third = _run(tmp_path, cache, *extra[:-1])        # one network per row now: the table is evaluated again
    assert third.returncode == 0 and "evaluating again" in third.stdout
    assert "per_network_seed" not in json.loads((out / "table.json").read_text())["rows"]["GrabS (ours)"]


def test_stage_clock_adds_the_time_of_earlier_interrupted_runs(tmp_path):
    from src.stages.pipeline import StageClock

    now = [100.0]
    path = tmp_path / "elapsed.json"
    with StageClock(path, every=3600, clock=lambda: now[0]) as clock:   # heartbeats by hand, on a fake clock
        now[0] += 4.0
        clock.write()
        now[0] += 1.0                                                   # a kill now leaves the last heartbeat
        assert json.loads(path.read_text())["seconds"] == pytest.approx(4.0)
    assert json.loads(path.read_text())["seconds"] == pytest.approx(5.0)
    resumed = StageClock(path, every=3600, clock=lambda: now[0])       # the stage resumed: starts from the total
    assert resumed.before == pytest.approx(5.0)
    with resumed:
        now[0] += 2.5
    assert resumed.seconds() == pytest.approx(7.5) and json.loads(path.read_text())["seconds"] == pytest.approx(7.5)


@pytest.mark.slow
def test_pretrained_prior_is_evaluated_not_trained(tmp_path):
    """prior.pretrained: the prior stage evaluates the bundle (no training) and stage 2 scores with it;
    a missing bundle or one of another kind is a one-line error."""
    from pathlib import Path

    from src.core.errors import GrabsError
    from src.stages.pipeline import Pipeline

    fixture = Path(__file__).resolve().parent / "fixtures" / "quick_prior.pt"
    base = ["experiment=smoke", f"data.cache_dir={tmp_path / 'cache'}", f"run.root={tmp_path}"]
    pipe = Pipeline(load_config(base + [f"prior.pretrained={fixture}"]), tmp_path / "p")
    summary = pipe.stage("prior", lambda d: pipe._evaluate_pretrained(fixture, d))
    assert summary["pretrained"] == str(fixture) and 0.0 <= summary["verdict_auc"] <= 1.0
    assert (tmp_path / "p" / "prior" / "eval" / "prior_eval.json").exists()
    assert not (tmp_path / "p" / "prior" / "checkpoints" / "generative.pt").exists()  # nothing was trained
    with pytest.raises(GrabsError, match="does not exist"):
        pipe._evaluate_pretrained(tmp_path / "none.pt", tmp_path / "q")
    other = Pipeline(load_config(base + ["prior=diffusion", f"prior.pretrained={fixture}"]), tmp_path / "a")
    with pytest.raises(GrabsError, match="is a prior of kind vae but prior=diffusion"):
        other._evaluate_pretrained(fixture, tmp_path / "a")


def test_the_paper_agent_row_sets_each_of_our_options_to_the_papers_value():
    from src.stages.pipeline import paper_agent_overrides

    assert paper_agent_overrides(load_config(["experiment=paper"])) == {}
    ours = load_config(["experiment=paper", "rl.container.structure.distance=0.02", "rl.masks.min_hits=2",
                        "rl.reward.side.margin=0.05"])
    assert paper_agent_overrides(ours) == {"rl.container.structure.distance": None, "rl.masks.min_hits": 1,
                                           "rl.reward.side.margin": None}


def test_the_paper_reward_row_can_be_left_out():
    from src.stages.pipeline import paper_agent_overrides, paper_reward_row

    quick = load_config(["experiment=quick"])
    assert paper_reward_row(quick) == paper_agent_overrides(quick) != {}
    assert paper_reward_row(load_config(["experiment=quick", "baselines.paper_reward=false"])) == {}
    assert paper_reward_row(load_config(["experiment=demo"])) == {}


def test_a_row_of_several_network_seeds_is_their_mean():
    from src.stages.pipeline import mean_over_seeds, seed_stage

    one = {m: 0.5 for m in METRIC_COLUMNS} | {"scenes": 3}
    two = {m: 0.7 for m in METRIC_COLUMNS} | {"scenes": 3}
    assert mean_over_seeds([one], 4) is one
    row = mean_over_seeds([one, two], 4)
    assert row["AP50"] == pytest.approx(0.6) and row["scenes"] == 3
    assert row["per_network_seed"] == {"4": {"AP": 0.5, "AP50": 0.5, "AP25": 0.5}, "5": {"AP": 0.7, "AP50": 0.7, "AP25": 0.7}}
    assert [seed_stage("seg_gt", k) for k in range(3)] == ["seg_gt", "seg_gt_s1", "seg_gt_s2"]


def test_network_seeds_below_one_are_refused(tmp_path):
    from src.core.errors import GrabsError
    from src.stages.pipeline import Pipeline

    for bad in ("0", "1.5"):
        with pytest.raises(GrabsError, match=r"seg.network_seeds=.* is out of range: expects an integer >= 1"):
            Pipeline(load_config(["experiment=smoke", f"seg.network_seeds={bad}"]), tmp_path)
