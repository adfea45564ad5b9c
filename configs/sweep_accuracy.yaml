# The accuracy check of docs/tracking.md: the six synthetic sequences, their first 60 usable
# frames (6-65), the paper's 27,393-vertex body, evaluations {500, 1500, 5000}, seeds 0 and 1, all
# seven cameras, the flat and the hierarchical search. About an hour on 2 cores.
#   mmocap sweep configs/sweep_accuracy.yaml && mmocap report results/sweeps/accuracy
base_config: default.yaml          # relative to this file
base:
  sequence:
    first_frame: 6
    last_frame: 65
  tracker:
    strategy: threads-simd
    optimizer: cmaes               # as measured in docs/tracking.md: CMA-ES started at the previous pose
    prediction: 0.0
grid:
  tracker.search: [flat, hierarchical]
  tracker.seed: [0, 1]
  sequence.name: [S1_Gestures, S1_Walking, S2_Gestures, S2_Walking, S3_Gestures, S3_Walking]
  body.vertices: [27393]
  tracker.evaluations: [500, 1500, 5000]
output: results/sweeps/accuracy
