import json
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.slow
def test_prior_table_script_smoke(tmp_path):
    root = Path(__file__).resolve().parents[2]
    res = subprocess.run([sys.executable, str(root / "benchmarks" / "prior_table.py"), "--experiment", "smoke",
                          "--out", str(tmp_path / "out"), "--runs", str(tmp_path / "runs"),
                          f"data.cache_dir={tmp_path / 'cache'}"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    table = (tmp_path / "out" / "smoke" / "prior_table.md").read_text()
    assert "| vae |" in table and "| ae |" in table and "| diffusion |" in table
    data = json.loads((tmp_path / "out" / "smoke" / "prior_table.json").read_text())
    assert set(data["rows"]) == {"vae", "ae", "diffusion"}
    # the diffusion run reused the VAE's f_R and f_G instead of training them again
    rows = (tmp_path / "runs" / "prior-table-smoke-diffusion" / "orientation.csv")
    assert not rows.exists()


def test_prior_table_kinds_need_the_vae_run_first(tmp_path):
    root = Path(__file__).resolve().parents[2]
    res = subprocess.run([sys.executable, str(root / "benchmarks" / "prior_table.py"), "--experiment", "smoke",
                          "--out", str(tmp_path / "out"), f"data.cache_dir={tmp_path / 'cache'}",
                          "--runs", str(tmp_path / "runs"), "--kinds", "ae", "seed=0"],
                         capture_output=True, text=True)  # overrides may sit between the options
    assert res.returncode != 0 and "run --kinds vae first" in res.stderr
    assert not (tmp_path / "out").exists()
