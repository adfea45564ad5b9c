# A small sweep that finishes in minutes on 2 cores (docs/sweeps.md has the measured time):
# 2 short synthetic sequences x evaluations {150, 300, 900} x 13,695 vertices x 2 seeds = 12 runs
# of 10 frames each on 3 cameras. Three configurations and two sequences are the least the
# report's Friedman test needs.
#   mmocap sweep configs/sweep_quick.yaml && mmocap report results/sweeps/quick
base_config: default.yaml          # relative to this file
base:
  sequence:
    short: true                    # the ~30-frame variants (usable frames 6-30)
    cameras: [C1, C2, C3]
    first_frame: 6
    last_frame: 15
  tracker:
    strategy: threads-simd
grid:
  tracker.seed: [0, 1]
  sequence.name: [S1_Walking, S2_Walking]
  body.vertices: [13695]
  tracker.evaluations: [150, 300, 900]
output: results/sweeps/quick
