"""The reward benchmark on the shipped trained prior: it runs, its three scorers agree bit for bit,
and its cost breakdown adds up."""
import json
from pathlib import Path

from benchmarks.bench_reward import main
from priors.service import VERDICT_STEPS

FIXTURE = Path(__file__).resolve().parent.parent / "fixtures" / "quick_prior.pt"


def test_bench_reward_on_the_trained_prior(tmp_path):
    result = main([str(FIXTURE), "--rooms", "1", "--per-room", "8", "--points", "512", "--repeats", "2",
                   "--out", str(tmp_path / "out"), "--objects-cache", str(tmp_path / "objects")])
    saved = json.loads((tmp_path / "out" / "reward.json").read_text())
    assert saved["containers"] == 8 and len(saved["run_seconds"]["naive"]) == 2 and saved["batched_per_s"] == result["batched_per_s"]
    assert saved["identical_verdicts"] and saved["max_mask_difference_points"] == 0
    assert saved["cache"]["hits"] == 8                      # the warm pass: every verdict cached
    for scorer, total in (("naive", 8 / saved["naive_per_s"]), ("batched", 8 / saved["batched_per_s"])):
        stages = saved["stage_seconds"][scorer]
        assert set(stages) == {*VERDICT_STEPS, "other"}
        assert all(stages[step] > 0 for step in VERDICT_STEPS)      # every step of the service ran, and was timed ...
        assert stages["other"] >= 0                          # ... inside this scorer's run (not across runs)
        assert abs(sum(stages.values()) - total) < 1e-6      # "other" closes the sum
    assert "| grid |" in (tmp_path / "out" / "reward.md").read_text()
