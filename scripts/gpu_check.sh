#!/usr/bin/env bash
# The prepared GPU check: at most ~10 minutes on one CUDA GPU, after `make setup GPU=1`.
#   1. the tests marked `gpu` (skipped on a CPU-only machine, run here);
#   2. the smoke pipeline, every stage on device=cuda;
#   3. timings, as JSON in $OUT_DIR (default results/gpu): paper-size segmentation inference per
#      20000-point room, one paper-size f_G and f_R training step (and the same on the CPU, for the
#      ratio), the reward service's containers per second at 50 containers, one PPO iteration.
# It ends with $OUT_DIR/gpu_check.json, the summary of all of them (scripts/gpu_summary.py).
# DEVICE=cpu runs the same steps on the CPU (a dry run of the script itself; slow at paper size).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
OUT=${OUT_DIR:-results/gpu}
DEVICE=${DEVICE:-cuda}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
mkdir -p "$OUT"
"$PY" - "$DEVICE" > "$OUT/device.json" <<'PYEOF'
import json, sys, torch
from src.core.device import resolve_device
from src.core.errors import GrabsError
try:
    device = resolve_device(sys.argv[1])
except GrabsError as exc:              # CUDA asked for and absent: one line, exit 2
    sys.exit(f"gpu_check: {exc}")
gpu = torch.cuda.get_device_name(device) if device.type == "cuda" else None
print(json.dumps({"device": str(device), "gpu": gpu, "torch": torch.__version__, "cuda": torch.version.cuda}))
PYEOF
REFERENCE=""; [ "$DEVICE" != "cpu" ] && REFERENCE="--reference-device cpu"

echo "== 1. tests marked gpu"
"$PY" -m pytest tests -m gpu -q -p no:cacheprovider 2>&1 | tee "$OUT/gpu_tests.txt"

echo "== 2. the smoke pipeline on device=$DEVICE"
start=$(date +%s)
"$PY" -m src.train pipeline experiment=smoke device="$DEVICE" run.root="$WORK/runs" run.results="$WORK/results" \
    data.cache_dir="$WORK/cache" run.name=gpu-smoke > "$OUT/smoke_pipeline.log" 2>&1
echo "{\"smoke_pipeline_seconds\": $(( $(date +%s) - start ))}" > "$OUT/smoke_pipeline.json"
cp "$WORK/results/smoke/table.json" "$OUT/smoke_table.json"

echo "== 3. timings"
"$PY" benchmarks/bench_seg.py --experiments paper --rooms 5 --train-steps 2 --device "$DEVICE" --out "$OUT"
"$PY" benchmarks/bench_prior_step.py --experiment paper --device "$DEVICE" $REFERENCE --steps 3 --out "$OUT"
"$PY" benchmarks/bench_reward.py weights/prior_synthetic.pt --rooms 2 --per-room 50 --repeats 1 --device "$DEVICE" \
    --objects-cache "$WORK/cache" --out "$OUT"
QUICK=(experiment=quick "data.cache_dir=$WORK/cache" data.scenes.train=3 data.scenes.val=1 data.scenes.test=1)
"$PY" - "${QUICK[@]}" <<'PYEOF'
import sys
from src.core.config import load_config
from src.data.generate import generate_rooms
from src.data.rooms import synthetic_rooms_dir
cfg = load_config(sys.argv[1:])   # only the rooms bench_rl reads (and the objects they hold)
for split in ("train", "val"):
    generate_rooms(cfg.data, int(cfg.seed), split, int(cfg.data.scenes[split]), synthetic_rooms_dir(cfg.data, int(cfg.seed)), progress=False)
PYEOF
"$PY" benchmarks/bench_rl.py "${QUICK[@]}" device="$DEVICE" rl.prior_checkpoint=weights/prior_synthetic.pt --iterations 3 --eval-scenes 1 \
    --runs "$WORK/bench-rl" --name ppo --out "$OUT"
"$PY" scripts/gpu_summary.py "$OUT"
