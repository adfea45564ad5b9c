#!/usr/bin/env bash
# The GPU check, for the first minutes on a machine with an NVIDIA GPU (about 7 minutes on an
# H100/H200, each step under its own time limit and all of them under an 8-minute budget):
#
#   1. versions: driver, toolkit, numba, the devices mmocap sees;
#   2. the device tests for real (with MMOCAP_REAL_GPU=1: tests/test_kernels_cuda.py and the GPU
#      strategies' cases of the kernel contract, tests/test_kernels_contract.py -m cuda);
#   3. the stress test: 300 full-size generations of varying populations, exact every time, the
#      device scratch clean afterwards;
#   4. the tiny device cases under compute-sanitizer memcheck, racecheck and synccheck, when it
#      is installed;
#   5. `mmocap bench` of threads-simd, cuda and (2+ GPUs) multi-cuda at 27,393 vertices for
#      populations 15, 100 and 500;
#   6. one short `mmocap track` with cuda whose poses must equal threads-simd's (the short
#      synthetic S1_Walking, rendered into a temporary folder meanwhile);
#   7. the cuda kernel variants timed side by side (scripts/gpu_check.py variants).
#
# Everything goes to files in the output folder: gpu_check.log (all output), steps.tsv, the
# bench_p*.json, variants.json, track.json, versions.txt and gpu_check.md, the Markdown to paste
# into docs/benchmarks.md (GPU name, tables, checks).
#
# Without a usable GPU the GPU steps are skipped with a line saying why. --dry-run runs the CPU
# parts at toy size (the bench with the numpy strategy on a tiny scene, the summary) in seconds:
# tests/test_gpu_check.py runs it so that the script cannot rot.
#
# Usage: bash scripts/gpu_check.sh [--dry-run] [--out DIR]   (from anywhere; DIR defaults to
# $OUT if set, else a new temporary folder). Exit status: 1 if any step failed, else 0.
set -uo pipefail

dry_run=0
out="${OUT:-}"
while (($#)); do
    case $1 in
        --dry-run) dry_run=1 ;;
        --out) out=${2:?--out needs a folder}; shift ;;
        -h | --help) sed -n '2,27p' "$0"; exit 0 ;;
        *) echo "gpu_check.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
    shift
done
[[ -n $out ]] || out=$(mktemp -d "${TMPDIR:-/tmp}/gpu_check.XXXXXX")
mkdir -p "$out" || exit 2
out=$(cd "$out" && pwd)
cd "$(dirname "$0")/.." || exit 2
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"  # this checkout's mmocap, installed or not
log="$out/gpu_check.log"
: >"$log"
: >"$out/steps.tsv"
failed=()
budget_end=$((SECONDS + 480))

# The real device, not the simulator.
unset NUMBA_ENABLE_CUDASIM MMOCAP_REAL_GPU

note() { echo "$*" | tee -a "$log"; }

step() {  # step NAME LIMIT_S COMMAND...: run it within the budget, log its output, record the result
    local name=$1 limit=$2
    shift 2
    local left=$((budget_end - SECONDS))
    if ((left < 15)); then
        skip "$name" "the 8-minute budget is spent"
        return
    fi
    ((limit <= left)) || limit=$left
    note "=== $name ($(date -u +%H:%M:%S), limit ${limit}s): $*"
    local start=$SECONDS
    timeout "$limit" "$@" 2>&1 | tee -a "$log"
    local status=${PIPESTATUS[0]}
    local result=passed
    ((status == 0)) || { result="FAILED (exit $status)"; failed+=("$name"); }
    ((status != 124)) || result="FAILED (over ${limit}s)"
    note "=== $name: $result after $((SECONDS - start)) s"
    printf '%s\t%s\t%s\n' "$name" "$result" "$((SECONDS - start))" >>"$out/steps.tsv"
}

skip() {  # skip NAME REASON
    note "=== $1: skipped ($2)"
    printf '%s\t%s\t-\n' "$1" "skipped: $2" >>"$out/steps.tsv"
}

gpu_status=$(python -c "
from mmocap.kernels.cuda import cuda_available
from numba import cuda
available, reason = cuda_available()
print(len(cuda.gpus) if available else 0, reason)
" 2>&1 | tail -n 1)
n_gpus=${gpu_status%% *}
[[ $n_gpus =~ ^[0-9]+$ ]] || { gpu_status="0 the check itself failed: $gpu_status"; n_gpus=0; }
if ((n_gpus > 0)); then
    note "GPU check: ${gpu_status#* }; output in $out"
else
    note "GPU check: no usable GPU (${gpu_status#* }): the GPU steps are skipped; output in $out"
fi
on_gpu() {  # on_gpu NAME: true when NAME can run; else records it as skipped, saying why
    if ((n_gpus == 0)); then
        skip "$1" "no usable GPU"
    elif ((dry_run)); then
        skip "$1" "dry run"
    else
        return 0
    fi
    return 1
}

synth_pid=
if ((n_gpus > 0 && !dry_run)); then
    # Render the short sequence (~120 MB, kept out of the output folder) on the CPU while the
    # device tests run: about a minute.
    seqroot=$(mktemp -d "${TMPDIR:-/tmp}/gpu_check_sequences.XXXXXX")
    trap 'kill $synth_pid 2>/dev/null; rm -rf "$seqroot"' EXIT
    python -m mmocap synth S1_Walking --short --root "$seqroot" >"$out/synth.log" 2>&1 &
    synth_pid=$!
fi

step versions 60 bash -c "{ nvidia-smi || true; uptime; python -c '
import sys, numba, numpy
from numba import cuda
from mmocap.kernels.cuda import cuda_available, device_names
print(\"python\", sys.version.split()[0], \"numpy\", numpy.__version__, \"numba\", numba.__version__)
print(\"cuda_available:\", cuda_available())
print(\"device_names:\", device_names())
if cuda_available()[0]:
    try:
        print(\"cuda: driver\", \".\".join(map(str, cuda.cudadrv.driver.driver.get_version())),
              \"runtime\", \".\".join(map(str, cuda.runtime.get_version())),
              \"compute capability\", \".\".join(map(str, cuda.get_current_device().compute_capability)))
    except Exception as error:
        print(\"cuda: versions unknown:\", error)
'; } 2>&1 | tee '$out/versions.txt'"

pytest_cuda=(python -m pytest -q -p no:cacheprovider -rs tests/test_kernels_cuda.py)
! on_gpu tests || step tests 150 env MMOCAP_REAL_GPU=1 "${pytest_cuda[@]}" tests/test_kernels_contract.py -m cuda -k "not stress"
! on_gpu stress || step stress 120 env MMOCAP_REAL_GPU=1 "${pytest_cuda[@]}" -k stress

# The tiny device cases (the shared-tile variant for racecheck's sake) under each sanitizer tool.
if on_gpu sanitizer; then
    if command -v compute-sanitizer >/dev/null; then
        for tool in memcheck racecheck synccheck; do
            step "sanitizer-$tool" 60 env MMOCAP_REAL_GPU=1 compute-sanitizer --tool "$tool" --error-exitcode 1 \
                "${pytest_cuda[@]}" -k "two-cameras or shared-tile"
        done
    else
        skip sanitizer "compute-sanitizer is not installed"
    fi
fi

# The bench: the GPU strategies with a GPU; at toy size with numpy alone in a dry run.
if ((dry_run)); then
    skip bench "dry run: numpy alone, on a toy scene"
    step bench-p3 60 python -m mmocap bench --strategy numpy --vertices 500 --width 80 --height 60 \
        --cameras 2 --population 3 --repeats 2 --json "$out/bench_p3.json"
elif on_gpu bench; then
    strategies=(--strategy threads-simd --strategy cuda)
    ((n_gpus < 2)) || strategies+=(--strategy multi-cuda)
    for population in 15 100 500; do
        step "bench-p$population" 60 python -m mmocap bench "${strategies[@]}" --vertices 27393 \
            --population "$population" --repeats 20 --json "$out/bench_p$population.json"
    done
fi

if on_gpu track; then
    # Wait for the background render, then make sure it is complete (this renders what is missing).
    step synth 150 bash -c "while kill -0 $synth_pid 2>/dev/null; do sleep 1; done
        python -m mmocap synth S1_Walking --short --root '$seqroot'"
    for strategy in cuda threads-simd; do
        step "track-$strategy" 90 python -m mmocap track --quiet --strategy "$strategy" --set sequence.short=true \
            --set "sequence.root=$seqroot" --out "$out/track_$strategy"
    done
    step track-same-poses 30 python scripts/gpu_check.py same-poses "$out/track_cuda/poses.csv" \
        "$out/track_threads-simd/poses.csv" --json "$out/track.json"
fi

! on_gpu variants || step variants 75 python scripts/gpu_check.py variants "$out/variants.json" \
    --populations 15 100 500 --repeats 10 --budget-s 1

budget_end=$((SECONDS + 30))  # the summary runs whatever the budget left
step summary 30 python scripts/gpu_check.py summary "$out"

if ((${#failed[@]})); then
    note "FAILED: ${failed[*]} (see $log)"
    exit 1
fi
note "all steps passed or were skipped; results in $out (paste gpu_check.md into docs/benchmarks.md)"
