#!/usr/bin/env bash
# GPU builders (LBVH, PLOC) against wp.Mesh's constructors on one device, plus their CUDA tests.
# Usage: benchmarks/gpu_build.sh OUTDIR MESH...   (bvhlab importable as installed, CUDA present)
set -uo pipefail
out=$(mkdir -p "${1:?output folder}" && cd "$1" && pwd); shift
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$out/card.txt"
python3 -c "import warp; print('warp', warp.__version__)" | tee -a "$out/card.txt"
python3 - "$@" <<'PY' 2>&1 | tee "$out/gpu_build.txt"
import sys
from bvhlab.lab import gpu_build_bench as g
print(g.format_rows(g.run(sys.argv[1:], backend="warp-cuda", repeat=5)))
PY
