# The six synthetic sequences generated with another seed (scene, motion variations, noise and
# simulated keypoints: sequences no setting was tuned on), written as recordings, tracked with and
# without the simulated keypoints as configs/sweep_recordings.yaml tracks seed 0's
# (docs/recordings.md).
#   mmocap synth --seed 1 --root data/sequences-seed1 --recording && mmocap sweep configs/sweep_recordings_seed1.yaml
base_config: default.yaml
base:
  body:
    vertices: 27393          # the study's body (the default is 13,695 since)
    arm_lengths: height      # the template's arms at the height, as when these runs were made (measured since)
  tracker:
    previous_pass: false     # a refined pass's search alone, as when these runs were made (the previous pass's pose tried since)
  sequence:
    source: recording
  background:
    hidden_noise: 4.0        # the fill's fixed tolerance, the default when these runs were made (auto since)
    refine_passes: 0         # no refinement but in the refined arm, the default when these runs were made (auto since)
    floor_transfer: false    # the hidden floor filled in from around it, as when these runs were made (transferred since)
    core_prior: false        # the whole standing cylinder left out of a keypoint-free background, as then
arms:
  keypoints: {sequence.keypoints: true}
  silhouettes: {sequence.keypoints: false}
grid:
  tracker.seed: [0]
  arm: [keypoints, silhouettes]
  sequence.root:
    - data/sequences-seed1/recordings/S1_Walking
    - data/sequences-seed1/recordings/S2_Walking
    - data/sequences-seed1/recordings/S3_Walking
    - data/sequences-seed1/recordings/S1_Gestures
    - data/sequences-seed1/recordings/S2_Gestures
    - data/sequences-seed1/recordings/S3_Gestures
output: results/sweeps/recordings-seed1
