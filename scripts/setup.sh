#!/usr/bin/env bash
# One-shot set-up on a fresh machine: system libraries for open3d, a virtual
# environment, torch 2.13.0 (CPU build, installed first so nothing pulls a CUDA
# build), then this project with its dev extra. Safe to re-run.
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
if [ ${#missing[@]} -gt 0 ]; then
    echo "[setup] installing system libraries: ${missing[*]}"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi

if [ ! -x "$VENV/bin/python" ]; then
    echo "[setup] creating $VENV"
    "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --upgrade pip
"$VENV/bin/python" -m pip install -q "torch==2.13.0"
"$VENV/bin/python" -m pip install -q -e ".[dev]"
"$VENV/bin/python" -c "import torch, torchrl, tensordict, open3d, trimesh, skimage, omegaconf; print('[setup] ok: torch', torch.__version__, 'torchrl', torchrl.__version__, 'open3d', open3d.__version__)"
