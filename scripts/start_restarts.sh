#!/bin/bash
# The limbs restarted after each pass's first frame's search (tracker.start_limb_restarts), against
# the default without them: the fifteen synthetic recordings of docs/recordings.md (seed 0's six,
# seed 1's six, seed 2's three gestures), without keypoints, their first pass alone
# (background.refine_passes=0) over frames 1-30, where the rest pose's arms are lost if they are.
# Resumable: a finished run is skipped. Needs the recordings:
#   mmocap synth --recording; mmocap synth --recording --seed 1 --root data/sequences-seed1
#   mmocap synth --recording --seed 2 --root data/sequences-seed2 S1_Gestures S2_Gestures S3_Gestures
# Then: python scripts/paired_runs.py results/recordings/start-restarts-30/64 \
#   results/recordings/start-restarts-30/off --names "first-frame restarts" "without" --out ...
# Usage: scripts/start_restarts.sh [SAMPLES ...]   (default: 0 64; 0 is the "off" folder)
set -euo pipefail
cd "$(dirname "$0")/.."
runs=()
for seed in 0 1; do
  for sequence in S1_Walking S2_Walking S3_Walking S1_Gestures S2_Gestures S3_Gestures; do
    runs+=("s$seed-$sequence:data/sequences$([ $seed = 0 ] || echo -seed$seed)/recordings/$sequence")
  done
done
for sequence in S1_Gestures S2_Gestures S3_Gestures; do
  runs+=("s2-$sequence:data/sequences-seed2/recordings/$sequence")
done
samples_list=("$@")
[ ${#samples_list[@]} -eq 0 ] && samples_list=(0 64)
for run in "${runs[@]}"; do  # each run with and without, so that a stopped set is still paired
  for samples in "${samples_list[@]}"; do
    name=$([ "$samples" = 0 ] && echo off || echo "$samples")
    echo "== $name ${run%%:*}"
    mmocap track --recording "${run#*:}" --set body.vertices=27393 --set sequence.keypoints=false \
      --set background.refine_passes=0 --set sequence.last_frame=30 \
      --set tracker.start_limb_restarts="$samples" --quiet \
      --out "results/recordings/start-restarts-30/$name/${run%%:*}"
  done
done
