# The lean CMA-ES against the paper's (docs/tracking.md, "The lean sep-CMA-ES loop"): flat CMA-ES
# started at the previous pose, 1500 evaluations, the six synthetic sequences, frames 6-65, the
# 27,393-vertex body, seeds 0-2. The arms: full, pycma's default CMA-ES (the paper's search, as in
# the paper grid's flat-cmaes arm); lean, sep-CMA-ES run by the NumPy loop
# (tracker.cmaes: {covariance: diagonal, implementation: numpy}), which sends pycma's sep-CMA-ES
# candidates. hierarchical-full and hierarchical-lean are the same two in the hierarchical search
# (its stages run passive CMA, as tracker.cmaes.active: null means there). The report's time
# split shows CMA-ES's own share of each arm's frame.
#   mmocap sweep configs/sweep_cmaes_lean.yaml && mmocap report results/sweeps/cmaes_lean
#   python scripts/compare_arms.py results/sweeps/cmaes_lean --against full
base_config: default.yaml          # relative to this file
base:
  sequence:
    first_frame: 6
    last_frame: 65
  tracker:
    strategy: threads-simd
    search: flat
    optimizer: cmaes
    prediction: 0.0
    evaluations: 1500
arms:
  full: {}
  lean: {tracker.cmaes.covariance: diagonal, tracker.cmaes.implementation: numpy}
  hierarchical-full: {tracker.search: hierarchical}
  hierarchical-lean: {tracker.search: hierarchical, tracker.cmaes.covariance: diagonal, tracker.cmaes.implementation: numpy}
grid:
  tracker.seed: [0, 1, 2]
  sequence.name: [S1_Gestures, S1_Walking, S2_Gestures, S2_Walking, S3_Gestures, S3_Walking]
  body.vertices: [27393]
  arm: [full, lean, hierarchical-full, hierarchical-lean]
output: results/sweeps/cmaes_lean
