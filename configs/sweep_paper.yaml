# The paper's accuracy/cost study (section 6, Tables 1 and 3, Figs. 3 and 4): six sequences x
# evaluations {500, 1500, 3000, 5000} x vertices {27393, 20544, 13695} x 10 seeds = 720 runs of
# the full synthetic sequences, all seven cameras, strategy threads-simd.
#   mmocap sweep configs/sweep_paper.yaml --workers 2          # local, or
#   mmocap sweep configs/sweep_paper.yaml --scheduler tcp://HOST:8786   # a Dask cluster
#   mmocap report results/sweeps/paper
# The seed is the outermost grid key, so runs go seed by seed: after the first 72 runs the report
# already has a complete Table 3 (one seed each), and every later seed refines it.
base_config: default.yaml          # relative to this file
base:
  tracker:
    strategy: threads-simd
grid:
  tracker.seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  sequence.name: [S1_Gestures, S1_Walking, S2_Gestures, S2_Walking, S3_Gestures, S3_Walking]
  body.vertices: [27393, 20544, 13695]
  tracker.evaluations: [500, 1500, 3000, 5000]
output: results/sweeps/paper
