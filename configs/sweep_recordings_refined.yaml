# The synthetic recordings of three generator seeds tracked without keypoints at the defaults of
# 2026-12-24: the background refined once from the first pass's tracked body
# (background.refine_passes: auto), each run's first pass in its previous-pass/ folder, which
# compare_arms.py --previous-passes sets against it. 1500 evaluations, 27,393 vertices, all 300
# frames, tracker seed 0 (docs/recordings.md).
#   mmocap synth --recording && mmocap synth --recording --seed 1 --root data/sequences-seed1 &&
#   mmocap synth S1_Gestures S2_Gestures S3_Gestures --recording --seed 2 --root data/sequences-seed2 &&
#   mmocap sweep configs/sweep_recordings_refined.yaml &&
#   python scripts/compare_arms.py results/sweeps/recordings-refined --against "silhouettes (first pass)" --previous-passes
base_config: default.yaml
base:
  body:
    vertices: 27393          # the study's body (the default is 13,695 since)
  sequence:
    source: recording
arms:
  silhouettes: {sequence.keypoints: false}
grid:
  tracker.seed: [0]
  arm: [silhouettes]
  sequence.root:
    - data/sequences/recordings/S1_Walking
    - data/sequences/recordings/S2_Walking
    - data/sequences/recordings/S3_Walking
    - data/sequences/recordings/S1_Gestures
    - data/sequences/recordings/S2_Gestures
    - data/sequences/recordings/S3_Gestures
    - data/sequences-seed1/recordings/S1_Walking
    - data/sequences-seed1/recordings/S2_Walking
    - data/sequences-seed1/recordings/S3_Walking
    - data/sequences-seed1/recordings/S1_Gestures
    - data/sequences-seed1/recordings/S2_Gestures
    - data/sequences-seed1/recordings/S3_Gestures
    - data/sequences-seed2/recordings/S1_Gestures
    - data/sequences-seed2/recordings/S2_Gestures
    - data/sequences-seed2/recordings/S3_Gestures
output: results/sweeps/recordings-refined
