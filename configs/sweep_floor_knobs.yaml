# Which realism knob makes the floor: neither and each knob alone for the paper's search
# (flat-cmaes) and the default, at 1500 evaluations, six sequences x seeds 0-2, frames 6-35,
# 27,393 vertices; and the default with both knobs at 13,695 vertices (the vertex-count choice):
# 7 arms x 18 = 126 runs. Both knobs at every budget: configs/sweep_floor.yaml.
#   mmocap sweep configs/sweep_floor_knobs.yaml      # ~35 min on 2 cores after the sequences exist
#   mmocap report results/floor/knobs
#   python scripts/floor_tables.py
base_config: default.yaml          # relative to this file
base:
  body:
    vertices: 27393          # the study's body (the default is 13,695 since)
  sequence:
    first_frame: 6
    last_frame: 35
  tracker:
    strategy: threads-simd
    evaluations: 1500
arms:
  none-default: {}
  none-flat-cmaes: {tracker.search: flat, tracker.optimizer: cmaes, tracker.prediction: 0.0}
  mismatch-default: {sequence.subject_mismatch: 1.0}
  mismatch-flat-cmaes: {sequence.subject_mismatch: 1.0, tracker.search: flat, tracker.optimizer: cmaes, tracker.prediction: 0.0}
  calibration-default: {sequence.calibration_error_px: 1.0}
  calibration-flat-cmaes: {sequence.calibration_error_px: 1.0, tracker.search: flat, tracker.optimizer: cmaes, tracker.prediction: 0.0}
  all-default-13695: {sequence.subject_mismatch: 1.0, sequence.calibration_error_px: 1.0, body.vertices: 13695}
grid:
  tracker.seed: [0, 1, 2]
  sequence.name: [S1_Gestures, S1_Walking, S2_Gestures, S2_Walking, S3_Gestures, S3_Walking]
  arm: [none-default, none-flat-cmaes, mismatch-default, mismatch-flat-cmaes, calibration-default, calibration-flat-cmaes, all-default-13695]
output: results/floor/knobs
