#!/usr/bin/env bash
# The GPU measurements of the README, on a machine with CUDA and warp importable.
# Usage: benchmarks/gpu_run.sh OUTDIR [ARMADILLO.tri]
# Writes OUTDIR/card.txt, OUTDIR/gpu_world.txt, OUTDIR/gpu_trace.txt (+ .json); set PNG=path to
# also write the article 10 render (needs OpenImageIO).
# bvhlab must be importable as installed (bvhlab.kernels maps to kernels/): the script runs from
# the output folder, so a checkout's bvhlab/ in the working directory cannot shadow it.
set -uo pipefail
out=$(mkdir -p "${1:?output folder}" && cd "$1" && pwd)
armadillo=$(realpath "${2:-../shared/data/armadillo.tri}")
cd "$out"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$out/card.txt"
python3 -c "import warp; print('warp', warp.__version__)" | tee -a "$out/card.txt"
python3 -m bvhlab.cli demo --world article10 --size 1024 --backend warp-cuda \
    --out "${PNG:-}" 2>&1 | tee "$out/gpu_world.txt"
python3 - <<'PY' 2>&1 | tee -a "$out/gpu_world.txt"
import time, numpy as np
from bvhlab.scenes import worlds
from bvhlab import tlas, binned, load
from bvhlab.core.rays import Rays
from bvhlab.backends.warp_trace import InstancedLaunch
blas = binned.build(load("icosphere:2000"))
times = []
for frame in range(11):  # article 6: TLAS rebuild + 1024x1024 primary rays a frame
    start = time.perf_counter()
    scene = worlds.article6(frame / 30, blas=blas)
    top = tlas.build(scene)
    b = np.stack([scene.world_bounds[:, 0].min(0), scene.world_bounds[:, 1].max(0)])
    InstancedLaunch(top, Rays.looking_at(b, 1024, 1024, direction=(0.3, 1.0, 0.8)), "warp-cuda")(None).result()
    times.append(time.perf_counter() - start)
print(f"article 6 on warp-cuda: frame {1e3 * np.median(times[1:]):.1f} ms (median of 10, TLAS build included)")
PY
# MESHES overrides the list (for a short run: MESHES="$armadillo spiky:1300000")
python3 -m bvhlab.cli bench trace --gpu --meshes ${MESHES:-"$armadillo" sphere:1300000 spiky:1300000} \
    --repeat ${REPEAT:-10} --sample ${SAMPLE:-512} --json "$out/gpu_trace.json" 2>&1 | tee "$out/gpu_trace.txt"
