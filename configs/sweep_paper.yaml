# The paper's accuracy/cost study (Cano et al., section 6: Tables 1 and 3, Figs. 3 and 4) on the
# six synthetic sequences, their first 60 usable frames (video frames 6-65), all seven cameras,
# strategy threads-simd: evaluations {500, 1500, 3000, 5000} x vertices {27393, 20544, 13695}
# x two arms x seeds 0-2 = 432 runs (6 x 4 x 3 x 2 x 3). The arms: flat-cmaes, the paper's
# search (one CMA-ES over all 39 parameters, started at the previous pose), and default, the
# tracker as it ships (configs/default.yaml). docs/paper.md puts the report beside the paper's tables.
#   mmocap sweep configs/sweep_paper.yaml --plan         # the runs, how many are finished, the cost left
#   mmocap sweep configs/sweep_paper.yaml                # in-process: the right choice on 2 cores
#   mmocap report results/paper                          # -> results/paper/report/ (one report per arm)
#   python scripts/paper_tables.py                       # fills the "ours" columns of docs/paper.md
# Time: about 3.4 hours on the quiet 2-core machine (docs/paper.md, "Running it"); a shared
# machine at load 10 takes several times longer. Up to 8 minutes more the first time, to render
# the six sequences and fill their mask caches.
# The seed is the outermost key: runs go seed by seed (144 runs, about 1.1 hours each), so a sweep
# stopped after a seed already reports every configuration on every sequence. To add seeds later,
# extend the list (tracker.seed: [0, 1, 2, 3, 4]) and run the same command from the same
# checkout (the sequences' absolute path is part of the base config): finished runs are skipped.
# Evaluations and the arm vary fastest, so cheap and dear runs alternate; the progress bar's
# time left is weighted by each run's evaluations x frames.
base_config: default.yaml          # relative to this file
base:
  sequence:
    first_frame: 6
    last_frame: 65
  tracker:
    strategy: threads-simd
arms:
  flat-cmaes: {tracker.search: flat, tracker.optimizer: cmaes, tracker.prediction: 0.0}
  default: {}
grid:
  tracker.seed: [0, 1, 2]
  sequence.name: [S1_Gestures, S1_Walking, S2_Gestures, S2_Walking, S3_Gestures, S3_Walking]
  body.vertices: [27393, 20544, 13695]
  tracker.evaluations: [500, 1500, 3000, 5000]
  arm: [flat-cmaes, default]
output: results/paper
