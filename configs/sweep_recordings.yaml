# The six synthetic sequences written as recordings (`mmocap synth --recording`): no background
# plate, a first pose found without ground truth (tracker.init: auto), the ground truth used only
# for scoring; with the simulated 2-D keypoints, without them, and without them on a background
# refined once from the tracked body (background.refine_passes), and without them on the cylinder
# narrowed to the visual hull of its masks (background.hull_prior). 1500 evaluations, 27,393
# vertices, all 300 frames, seed 0 (docs/recordings.md).
#   mmocap synth --recording && mmocap sweep configs/sweep_recordings.yaml && mmocap report results/sweeps/recordings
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
  refined: {sequence.keypoints: false, background.refine_passes: 1}
  hull: {sequence.keypoints: false, background.hull_prior: true}
grid:
  tracker.seed: [0]
  arm: [keypoints, silhouettes, refined, hull]
  sequence.root:
    - data/sequences/recordings/S1_Walking
    - data/sequences/recordings/S2_Walking
    - data/sequences/recordings/S3_Walking
    - data/sequences/recordings/S1_Gestures
    - data/sequences/recordings/S2_Gestures
    - data/sequences/recordings/S3_Gestures
output: results/sweeps/recordings
