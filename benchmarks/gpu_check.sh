#!/usr/bin/env bash
# MC-CNN on a CUDA GPU: one unattended run (a few minutes) that sets up what it needs and prints
# the figures: feature time per megapixel, cost-volume time, dense bad-2.0 of mccnn-fast and
# mccnn-accurate next to OpenCV SGBM HH, and CPU-vs-GPU agreement of the cost volumes.
#
#   bash benchmarks/gpu_check.sh [--device cuda|cpu] [--quick] [--data DIR] [--no-bench]
#
# Setup: a venv in ${MCCNN_VENV:-/tmp/motionstereo-gpu-venv} that sees the system's packages
# (so a CUDA build of PyTorch already on the machine is used as is); PyTorch is installed only
# when none with CUDA is importable (torch==${TORCH_VERSION:-2.13.0}, whose Linux wheel on PyPI
# is the CUDA build); mccnn==1.4.1 always with --no-deps (its opencv-python-headless requirement
# would replace opencv-contrib); this package runs from src/ (the matcher needs numpy, scipy,
# opencv, numba, pyyaml only; nothing is built). Offline machines: put the wheels in ./.whl
# (or WHEEL_DIR; .whl/ is git-ignored, so name it in the device run's carry), e.g. (the
# platform tag is needed, or pip finds nothing for another Python):
#   pip download --no-deps --only-binary=:all: --python-version 3.12 \
#       --platform manylinux_2_28_x86_64 -d .whl mccnn==1.4.1
# Data: Middlebury 2014 quarter-size scenes under --data (default ../shared/data/middlebury, or
# ./shared/data/middlebury); without them a synthetic pair is used.
set -euo pipefail
cd "$(dirname "$0")/.."
DEVICE=cuda; QUICK=""; BENCH=1; DATA=""
while [ $# -gt 0 ]; do
    case "$1" in
        --device) DEVICE="$2"; shift 2 ;;
        --quick) QUICK="--quick"; shift ;;
        --data) DATA="$2"; shift 2 ;;
        --no-bench) BENCH=0; shift ;;
        *) echo "unknown argument $1" >&2; exit 2 ;;
    esac
done
if [ -z "$DATA" ]; then
    for d in ../shared/data/middlebury shared/data/middlebury; do
        [ -d "$d/MiddEval3" ] && DATA="$d" && break
    done
fi
PY="${PYTHON:-python3}"
VENV="${MCCNN_VENV:-/tmp/motionstereo-gpu-venv}"
WHEELS="${WHEEL_DIR:-.whl}"
T0=$(date +%s)
if [ ! -x "$VENV/bin/python" ]; then
    echo "[gpu_check] creating $VENV (system site packages visible)"
    "$PY" -m venv --system-site-packages "$VENV"
fi
VPY="$VENV/bin/python"
pipi() {  # install from the local wheel folder first, then the index
    if [ -d "$WHEELS" ] && ls "$WHEELS"/*.whl >/dev/null 2>&1; then
        "$VPY" -m pip install -q --no-index --find-links "$WHEELS" "$@" 2>/dev/null && return 0
    fi
    "$VPY" -m pip install -q "$@"
}
if ! "$VPY" -c "import torch, sys; sys.exit(0 if ('$DEVICE' != 'cuda' or torch.cuda.is_available()) else 1)" 2>/dev/null; then
    echo "[gpu_check] installing torch==${TORCH_VERSION:-2.13.0}"
    pipi "torch==${TORCH_VERSION:-2.13.0}"
fi
for spec in numpy:numpy scipy:scipy cv2:opencv-contrib-python-headless numba:numba yaml:pyyaml; do
    "$VPY" -c "import ${spec%%:*}" 2>/dev/null || { echo "[gpu_check] installing ${spec#*:}"; pipi "${spec#*:}"; }
done
"$VPY" -c "import mc_cnn" 2>/dev/null || { echo "[gpu_check] installing mccnn==1.4.1 (--no-deps)"; pipi --no-deps "mccnn==1.4.1"; }
"$VPY" -c "import onnxruntime" 2>/dev/null || pipi "onnxruntime>=1.17" || echo "[gpu_check] no onnxruntime: ONNX path skipped"
# the package itself runs from the checkout (no build step, nothing fetched)
export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}"
"$VPY" - <<'EOF'
import importlib.metadata, torch, mc_cnn, cv2, numba, numpy
print(f"[gpu_check] torch {torch.__version__} cuda={torch.cuda.is_available()}"
      + (f" ({torch.cuda.get_device_name(0)})" if torch.cuda.is_available() else "")
      + f", mccnn {importlib.metadata.version('mccnn')}, opencv {cv2.__version__}, numba {numba.__version__}")
EOF
echo "[gpu_check] setup took $(( $(date +%s) - T0 )) s"

ARGS=(--device "$DEVICE")
[ -n "$QUICK" ] && ARGS+=("$QUICK")
[ -n "$DATA" ] && ARGS+=(--data "$DATA")
RC=0
PYTHONUNBUFFERED=1 "$VPY" benchmarks/mccnn_check.py "${ARGS[@]}" || RC=$?
if [ "$BENCH" = 1 ] && [ -z "$QUICK" ] && [ -n "$DATA" ]; then
    echo "[gpu_check] full Middlebury benchmark of the MC-CNN presets (device $DEVICE)"
    MOTIONSTEREO_MCCNN_DEVICE="$DEVICE" PYTHONUNBUFFERED=1 timeout 240 "$VPY" \
        benchmarks/middlebury.py --data "$DATA" --presets default,mccnn-fast,mccnn-accurate \
        --no-throughput || echo "[gpu_check] benchmark stopped (rc $?)"
fi
echo "[gpu_check] done in $(( $(date +%s) - T0 )) s"
exit $RC
