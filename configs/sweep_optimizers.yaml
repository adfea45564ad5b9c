# The stage optimisers compared (docs/tracking.md): CMA-ES, PSO, DE and the annealed particle
# filter behind the hierarchical search (the default when it was run), on the six synthetic sequences, their first 60
# usable frames (6-65), the paper's 27,393-vertex body, 500 and 1500 evaluations, seeds 0 and 1.
# 96 runs, several hours on 2 cores.
#   mmocap sweep configs/sweep_optimizers.yaml && mmocap report results/sweeps/optimizers
base_config: default.yaml          # relative to this file
base:
  sequence:
    first_frame: 6
    last_frame: 65
  tracker:                         # as measured in docs/tracking.md
    search: hierarchical
    prediction: 0.0
grid:                              # seeds, then budgets, outermost: a sweep cut short still compares every optimiser
  tracker.seed: [0, 1]
  tracker.evaluations: [500, 1500]
  tracker.optimizer: [cmaes, pso, de, apf]
  sequence.name: [S1_Gestures, S1_Walking, S2_Gestures, S2_Walking, S3_Gestures, S3_Walking]
  body.vertices: [27393]
output: results/sweeps/optimizers
