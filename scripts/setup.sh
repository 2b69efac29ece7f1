#!/usr/bin/env bash
# Sets up motionstereo on a fresh Debian machine with Python >= 3.11:
# the system library Open3D needs, a virtual environment in .venv and the package.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then
    echo "[setup] installing libusb-1.0-0 (needed by Open3D)"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq && $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi

PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null || PYTHON=python3
if [ ! -x .venv/bin/python ]; then
    echo "[setup] creating .venv with $PYTHON"
    "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
# torch is pinned: 2.13.0 is the CPU build (an unpinned torch pulls a multi-GB CUDA build).
.venv/bin/python -m pip install -q -e ".[test,mccnn]"
# MC-CNN weights ship inside the mccnn wheel; --no-deps keeps its opencv-python-headless
# requirement from replacing opencv-contrib-python-headless.
.venv/bin/python -m pip install -q --no-deps "mccnn==1.4.1"
echo "[setup] done: $(.venv/bin/python -c 'import motionstereo; print("motionstereo", motionstereo.__version__)')"
