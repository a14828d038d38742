#!/usr/bin/env bash
# The GPU check (docs/performance.md, "GPU") on a fresh machine with an NVIDIA GPU whose image has numba,
# numba-cuda, numpy, pandas, pyarrow, typer and rich: popsim from this checkout (laid out as its
# wheel installs it, nothing built or downloaded), then benchmarks/gpu_check.py.
#
#   bash benchmarks/gpu_check.sh             # writes $OUT/gpu_check.json (OUT default gpu-check)
#
# At most 8 minutes of wall time (--budget-s 450 plus the set-up), planned as: the GPU kernel's
# compile (about 30 s to PTX, as on a 2-core machine, then the driver's PTX-to-SASS), the CPU
# kernels' compile for the starts (1-2 min, in parallel in the CPU comparison's process), 10,000
# severe M3 members, the largest cohort up to 1,000,000 that the time left allows (from the
# 10,000-member rate), 1,000 members against the same members on two CPU cores. The JSON is
# written after every step, so a check cut short keeps what it measured.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-gpu-check}"
mkdir -p "$out"
nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.sm --format=csv \
    > "$out/nvidia-smi.csv" 2>&1 || echo "no nvidia-smi" > "$out/nvidia-smi.csv"

stage=$(mktemp -d)
cp -r popsim "$stage/popsim"
rm -f "$stage/popsim/cli.py"            # a link to ../cli.py in the checkout
cp cli.py "$stage/popsim/cli.py"
cp -r kernels "$stage/popsim/kernels"
cp -r cohorts "$stage/popsim/cohorts"
find "$stage" -name __pycache__ -prune -exec rm -rf {} +
export PYTHONPATH="$stage${PYTHONPATH:+:$PYTHONPATH}"
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$stage/numba-cache}"

python3 benchmarks/gpu_check.py --out "$out" "$@" 2>&1 | tee "$out/gpu_check.log"
