#!/usr/bin/env bash
# One-shot set-up on a fresh machine: system libraries for open3d, chromium (for the viewer test), a virtual
# environment, torch 2.13.0 (CPU build, installed first so nothing pulls a CUDA
# build), then this project with its dev extra. Safe to re-run.
#   GPU=1 bash scripts/setup.sh   (or `make setup GPU=1`): a CUDA build of torch 2.13.0 instead. pip's
#   configured index decides the build: the standard Linux wheel of torch is its CUDA build; set
#   TORCH_INDEX_URL to the wheel index of another CUDA variant. The install fails if torch then
#   sees no GPU, so a CPU build never passes for a GPU one.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
PY=${PYTHON:-python3}

# open3d-cpu needs libGL, libEGL, libX11, libudev and libusb-1.0 at import time.
missing=()
for pair in libGL.so.1:libgl1 libEGL.so.1:libegl1 libX11.so.6:libx11-6 \
            libudev.so.1:libudev1 libusb-1.0.so.0:libusb-1.0-0; do
    lib=${pair%%:*}; pkg=${pair##*:}
    ldconfig -p | grep -q "$lib" || missing+=("$pkg")
done
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
if [ ${#missing[@]} -gt 0 ]; then
    echo "[setup] installing system libraries: ${missing[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi
# chromium (headless) draws the 3D views in tests/test_viewer.py; without it that one test skips
if ! command -v chromium >/dev/null; then
    echo "[setup] installing chromium (the viewer's browser test)"
    { $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium; } \
        || echo "[setup] chromium could not be installed: tests/test_viewer.py's browser test will skip"
fi

if [ ! -x "$VENV/bin/python" ]; then
    echo "[setup] creating $VENV"
    "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --upgrade pip
if [ "${GPU:-0}" = "1" ]; then
    echo "[setup] GPU=1: installing a CUDA build of torch 2.13.0"
    "$VENV/bin/python" -m pip install -q --force-reinstall ${TORCH_INDEX_URL:+--index-url "$TORCH_INDEX_URL"} "torch==2.13.0"
    "$VENV/bin/python" -c "import sys, torch; ok = torch.version.cuda is not None and torch.cuda.is_available(); print('[setup] torch', torch.__version__, 'CUDA', torch.version.cuda, 'GPU visible:', ok); sys.exit(0 if ok else '[setup] GPU=1 but torch sees no CUDA GPU: set TORCH_INDEX_URL to a CUDA wheel index, check the driver')"
else
    "$VENV/bin/python" -m pip install -q "torch==2.13.0"
fi
"$VENV/bin/python" -m pip install -q -e ".[dev]"
"$VENV/bin/python" -c "import torch, torchrl, tensordict, open3d, trimesh, skimage, omegaconf; print('[setup] ok: torch', torch.__version__, 'torchrl', torchrl.__version__, 'open3d', open3d.__version__)"
