#!/usr/bin/env bash
# The wide layouts on a GPU: the CUDA cases of tests/test_wide.py, then every layout (bvh2,
# bvh4, bvh8, cwbvh) against wp.Mesh (lbvh, sah, cubql) on armadillo, sphere:1300000 and
# spiky:1300000, primary / incoherent / shadow rays, oracle agreement on sampled rays.
# Usage: benchmarks/gpu_wide.sh OUTDIR [ARMADILLO.tri]   (bvhlab importable as installed, with
# bvhlab.kernels; run from the checkout; BVHLAB_DATA = the folder of armadillo.tri for the tests).
# Writes OUTDIR/card.txt, gpu_wide_pytest.txt, gpu_wide.txt, gpu_wide.json.
set -uo pipefail
src=$(pwd)
out=$(mkdir -p "${1:?output folder}" && cd "$1" && pwd)
armadillo=$(realpath "${2:-../shared/data/armadillo.tri}")
export PYTHONUNBUFFERED=1 BVHLAB_DATA=${BVHLAB_DATA:-$(dirname "$armadillo")}
cd "$out"
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$out/card.txt"
python3 -c "import warp; print('warp', warp.__version__)" | tee -a "$out/card.txt"
cp -r "$src/tests" "$out/tests" && timeout ${TEST_S:-150} python3 -m pytest -q -p no:cacheprovider \
    tests/test_wide.py -k "cuda" -rs 2>&1 | tee "$out/gpu_wide_pytest.txt"; rm -rf "$out/tests"
timeout ${BENCH_S:-360} python3 "$src/benchmarks/gpu_wide.py" "$armadillo" ${MESHES:-sphere:1300000 spiky:1300000} \
    --repeat ${REPEAT:-5} --sample ${SAMPLE:-256} --json "$out/gpu_wide.json" 2>&1 | tee "$out/gpu_wide.txt"
