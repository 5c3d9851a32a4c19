#!/usr/bin/env bash
# Stage 8 on a GPU: the Whitted benchmark (1280x720, depth 4) on warp-cuda with the numpy
# reference in the same run, a 320x180 warp-cuda render saved for comparison with the CPU
# backends (OUTDIR/whitted_cuda.npy), and the CUDA cases of the test suite.
# Usage: benchmarks/gpu_whitted.sh OUTDIR  (bvhlab importable as installed; runs from OUTDIR)
# The robustness step needs trimesh there (carry its wheel, see the device README).
# Each step has a time limit (the device allows 10 minutes a call); ROBUST_S and SPHERE_S set two.
set -uo pipefail
src=$(pwd)
out=$(mkdir -p "${1:?output folder}" && cd "$1" && pwd)
cd "$out"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$out/card.txt"
python3 -c "import warp; print('warp', warp.__version__)" | tee -a "$out/card.txt"
timeout 200 python3 -m bvhlab.cli bench whitted --backends numpy warp-cuda --repeat 5 2>&1 | tee "$out/gpu_whitted.txt"
timeout 60 python3 - <<'PY' 2>&1 | tee -a "$out/gpu_whitted.txt"
import numpy as np
from bvhlab import scenes
from bvhlab.render import render
r = render(scenes.make("whitted"), 320, 180, backend="warp-cuda", progress=False)
np.save("whitted_cuda.npy", r.image)
print(f"320x180 warp-cuda render: {r.rays_cast} rays")
PY
cp -r "$src/tests" "$out/tests" && timeout 120 python3 -m pytest -q -p no:cacheprovider tests/test_whitted.py tests/test_kernels.py -k "cuda" -rs 2>&1 | tee "$out/gpu_pytest.txt"; rm -rf "$out/tests"
timeout ${ROBUST_S:-90} python3 -m bvhlab.cli robustness --backends warp-cuda --json "$out/robust_cuda.json" \
    --svg "$out/robust_cuda.svg" 2>&1 | tee "$out/robust_cuda.txt"
# the smooth 1.3M sphere row of the trace benchmark (not measured before)
timeout ${SPHERE_S:-110} python3 -m bvhlab.cli bench trace --gpu --meshes sphere:1300000 --repeat 5 --sample 256 \
    --json "$out/gpu_trace_sphere.json" 2>&1 | tee "$out/gpu_trace_sphere.txt"
