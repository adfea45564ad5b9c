# The error floor (docs/paper.md, "Why our errors are lower than the paper's"): the paper's search
# (flat-cmaes) and the default at 500/1500/3000/5000 evaluations on the six synthetic sequences
# with every realism knob on: a subject that is not the tracker's template (sequence.subject_mismatch 1)
# and a calibration 1 px off (sequence.calibration_error_px 1), seeds 0-2, frames 6-35,
# 27,393 vertices: 144 runs. Without the knobs: frames 6-35 of results/paper's runs (tracked on
# another machine; a run is causal, so these are what a 6-35 run tracks there), and on this one at
# 1500 evaluations in configs/sweep_floor_knobs.yaml, with each knob alone.
#   mmocap sweep configs/sweep_floor.yaml            # renders the knobbed sequences once, then ~55 min on 2 cores
#   mmocap report results/floor/all
#   python scripts/floor_tables.py                   # the tables and the plateau figure of docs/paper.md
base_config: default.yaml          # relative to this file
base:
  body:
    vertices: 27393          # the study's body (the default is 13,695 since)
  sequence:
    first_frame: 6
    last_frame: 35
    subject_mismatch: 1.0
    calibration_error_px: 1.0
  tracker:
    strategy: threads-simd
arms:
  flat-cmaes: {tracker.search: flat, tracker.optimizer: cmaes, tracker.prediction: 0.0}
  default: {}
grid:
  tracker.seed: [0, 1, 2]
  sequence.name: [S1_Gestures, S1_Walking, S2_Gestures, S2_Walking, S3_Gestures, S3_Walking]
  tracker.evaluations: [500, 1500, 3000, 5000]
  arm: [flat-cmaes, default]
output: results/floor/all
