#!/usr/bin/env bash
# One GPU session's measurements, in one call: the CUDA test cases, the warp binned builder on
# CUDA, the default intersection against the series' test, the GPU builders against wp.Mesh's
# constructors, the robustness
# suite on warp-cuda, and the wide layouts against wp.Mesh.
# Usage (from the checkout, warp importable, bvhlab not installed):
#   BVHLAB_DATA=folder-with-armadillo.tri benchmarks/gpu_all.sh OUTDIR
# Each step has its own time limit (STEP_S; PYTEST_S for the tests, WIDE_S for gpu_wide), so one
# slow step cannot eat the others; SKIP="name ..." leaves steps out.
set -uo pipefail
src=$(pwd)
out=$(mkdir -p "${1:?output folder}" && cd "$1" && pwd)
export PYTHONUNBUFFERED=1 BVHLAB_DATA=$(realpath "${BVHLAB_DATA:-../shared/data}")
armadillo="$BVHLAB_DATA/armadillo.tri"
# bvhlab as installed: the package with kernels/ as bvhlab.kernels and data/ as bvhlab.data
pkg=$(mktemp -d) && cp -r "$src/bvhlab" "$pkg/" && cp -r "$src/kernels" "$pkg/bvhlab/kernels"
[ -d "$src/data" ] && cp -r "$src/data" "$pkg/bvhlab/data"
export PYTHONPATH="$pkg${PYTHONPATH:+:$PYTHONPATH}"
work=$(mktemp -d) && cp -r "$src/tests" "$work/tests" && cp "$src/pyproject.toml" "$work/" && cd "$work"
step() {
  local name=$1; shift
  case " ${SKIP:-} " in *" $name "*) echo "== $name (skipped: SKIP)"; return ;; esac
  echo "== $name"; timeout "${STEP_S:-150}" "$@" 2>&1 | tee "$out/$name.txt"
}
{ nvidia-smi --query-gpu=name,driver_version --format=csv,noheader; python3 -c "import warp; print('warp', warp.__version__)"; } | tee "$out/card.txt"
STEP_S=${PYTEST_S:-${STEP_S:-150}} step pytest_cuda python3 -m pytest -q -p no:cacheprovider -rs -k "cuda" tests/test_kernels.py \
    tests/test_gpu_build.py tests/test_wide.py tests/test_whitted.py tests/test_tlas.py \
    tests/test_warp_binned.py tests/test_twobox.py tests/test_wide4.py
step warp_binned python3 "$src/benchmarks/warp_binned.py" "$armadillo" sphere:1300000 \
    --backend warp-cuda --threads 1 --repeat 5 --levels --json "$out/warp_binned.json"
step intersection_default python3 "$src/benchmarks/intersection_default.py" "$armadillo" \
    --backend warp-cuda --size 1920 --incoherent 4000000 --repeat 5
step gpu_build python3 -c "import sys; from bvhlab.lab import gpu_build_bench as g; \
print(g.format_rows(g.run(sys.argv[1:], backend='warp-cuda', repeat=5)))" "$armadillo" sphere:1300000
step robustness python3 -m bvhlab.cli robustness --quick --backends warp-cuda --json "$out/robustness.json" --svg "$out/robustness.svg"
STEP_S=${WIDE_S:-240} step gpu_wide python3 "$src/benchmarks/gpu_wide.py" "$armadillo" ${MESHES:-sphere:1300000 spiky:1300000} \
    --repeat 5 --sample 128 --json "$out/gpu_wide.json"
