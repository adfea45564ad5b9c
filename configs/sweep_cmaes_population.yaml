# The population check of docs/tracking.md ("pycma's sent-solutions archive, bypassed"): flat
# CMA-ES at 1500 evaluations with populations 20, 30 and 40 (75, 50 and 37 pycma generations a
# frame) on the six synthetic sequences, frames 6-65, the 27,393-vertex body, seeds 0-2. The
# population-20 runs are the paper grid's flat-cmaes arm at that point. About 19 minutes on 2 cores
# (its 36 runs at 30 and 40 took 12 min 36 s).
#   mmocap sweep configs/sweep_cmaes_population.yaml && mmocap report results/sweeps/cmaes_population
base_config: default.yaml          # relative to this file
base:
  sequence:
    first_frame: 6
    last_frame: 65
  tracker:
    strategy: threads-simd
    optimizer: cmaes
    prediction: 0.0
    evaluations: 1500
grid:
  tracker.seed: [0, 1, 2]
  sequence.name: [S1_Gestures, S1_Walking, S2_Gestures, S2_Walking, S3_Gestures, S3_Walking]
  body.vertices: [27393]
  tracker.population: [20, 30, 40]
output: results/sweeps/cmaes_population
