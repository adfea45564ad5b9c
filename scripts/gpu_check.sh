#!/usr/bin/env bash
# GPU check on a machine with an NVIDIA GPU: the CUDA tests on the real device, then the GPU
# benchmark at the paper's setting (27,393 vertices, 640x480, 7 cameras) for populations 15, 100
# and 500 (15 is the tracker's; it cannot fill an H100, the larger ones show the kernel's rate).
#
# Usage: bash scripts/gpu_check.sh            (from the repository root, mmocap's dependencies installed)
# Output: ${OUT:-results/gpu_check}/gpu_check.log and bench_gpu*.json (5 files). About 3 minutes
# on an H100, compiles included; each step has its own timeout so the whole stays under 6 minutes.
# Exit status: non-zero if any step failed (the later steps still run).
set -uo pipefail
cd "$(dirname "$0")/.."

out="${OUT:-results/gpu_check}"
mkdir -p "$out"
log="$out/gpu_check.log"
: >"$log"
failed=()

# The real device, not the simulator. (numba finds NVVM in CUDA_HOME, pip's nvidia-cuda-nvcc or
# /usr/local/cuda; the versions step prints whether it did.)
unset NUMBA_ENABLE_CUDASIM

step() {  # step NAME TIMEOUT_S COMMAND...: run it, log its output, remember a failure
    local name=$1 limit=$2
    shift 2
    echo "=== $name ($(date -u +%H:%M:%S), limit ${limit}s): $*" | tee -a "$log"
    local start=$SECONDS
    timeout "$limit" "$@" 2>&1 | tee -a "$log"
    local status=${PIPESTATUS[0]}
    echo "=== $name: exit $status after $((SECONDS - start)) s" | tee -a "$log"
    [[ $status -eq 0 ]] || failed+=("$name")
}

step nvidia-smi 15 nvidia-smi
step versions 30 python -c "
import numba, numpy, sys
from numba import cuda
print('python', sys.version.split()[0], 'numpy', numpy.__version__, 'numba', numba.__version__, 'cuda target', getattr(cuda, 'implementation', '?'))
from mmocap.kernels.cuda import cuda_available, device_names
print('cuda_available:', cuda_available())
print('device_names:', device_names())
cuda.detect()
"
# In-process on the device: exact counts against the NumPy reference (tiny scenes and full size),
# masks reloaded, growth, multi-cuda == cuda, the bitwise prologue, PTX without FMA.
step tests 140 env MMOCAP_REAL_GPU=1 python -m pytest -q -p no:cacheprovider -rs tests/test_kernels_cuda.py

# python -m mmocap.cli: works uninstalled, and maps library errors to one line.
bench=(python -m mmocap.cli bench --strategy threads-simd --strategy cuda --strategy multi-cuda --vertices 27393)
step bench-p15 55 "${bench[@]}" --population 15 --json "$out/bench_gpu.json"
step bench-p100 40 "${bench[@]}" --population 100 --repeats 10 --json "$out/bench_gpu_p100.json"
step bench-p500 40 "${bench[@]}" --population 500 --repeats 5 --json "$out/bench_gpu_p500.json"

if ((${#failed[@]})); then
    echo "FAILED: ${failed[*]} (see $log)" | tee -a "$log"
    exit 1
fi
echo "all steps passed; logs in $out" | tee -a "$log"
