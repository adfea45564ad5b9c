# pycma's variants in the paper's flat search (docs/tracking.md, "CMA-ES variants"): flat CMA-ES
# started at the previous pose, 1500 evaluations, the six synthetic sequences, frames 6-65, the
# 27,393-vertex body, seeds 0-2. The arms: full, pycma's default (the paper's search, as in the
# paper grid's flat-cmaes arm); passive, without active CMA's negative update
# (tracker.cmaes.active: false); diagonal, sep-CMA-ES (tracker.cmaes.covariance: diagonal); and
# diagonal-40 and diagonal-80, sep-CMA-ES with populations of 40 and 80 (37 and 18 generations a
# frame instead of 75).
#   mmocap sweep configs/sweep_cmaes_variants.yaml && mmocap report results/sweeps/cmaes_variants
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
  passive: {tracker.cmaes.active: false}
  diagonal: {tracker.cmaes.covariance: diagonal}
  diagonal-40: {tracker.cmaes.covariance: diagonal, tracker.population: 40}
  diagonal-80: {tracker.cmaes.covariance: diagonal, tracker.population: 80}
grid:
  tracker.seed: [0, 1, 2]
  sequence.name: [S1_Gestures, S1_Walking, S2_Gestures, S2_Walking, S3_Gestures, S3_Walking]
  body.vertices: [27393]
  arm: [full, passive, diagonal, diagonal-40, diagonal-80]
output: results/sweeps/cmaes_variants
