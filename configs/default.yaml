# The built-in default run of `mmocap track`: the synthetic S1 Walking sequence (generated into
# data/sequences/ on first use), all 7 cameras, the 13,695-vertex body (the paper's smallest: as
# accurate as its 27,393 once the subject is not the tracker's template, and a third faster;
# docs/paper.md, "Why our errors are lower than the paper's") and 1500 evaluations per frame,
# searched with PSO over all 39 parameters from a constant-velocity start.
# Every key can be overridden: mmocap track --set tracker.evaluations=500
sequence:
  source: synthetic        # synthetic | humaneva | recording (a folder: docs/recordings.md)
  name: S1_Walking         # S1|S2|S3 _ Walking|Gestures (synthetic source)
  root: data/sequences     # synthetic cache folder, or the HumanEva-I root
  subject: null            # HumanEva-I only: S1, S2, S3
  action: null             # HumanEva-I only: Walking, Gestures, ...
  trial: 1
  short: false             # true: the ~30-frame variant
  cameras: null            # null = all; e.g. [C1, C2, C3]
  first_frame: null        # video frame numbers, inclusive; null = the whole sequence
  last_frame: null
  image_scale: null        # working resolution; null = 1, or for recordings the factor to 480 px on the longest side
  calibration: null        # recording: the calibration file, when calibration/ holds several
  keypoints: true          # recording: use pose/<camera>_json/ keypoints when there are some
body:
  vertices: 13695          # or 27k / 20k / 13k
  measurements: null       # null = the sequence's subject.yaml; e.g. {height: 1.75, thigh: 0.44}
  seed: 0
  arm_lengths: silhouettes  # refined keypoint-free runs: arms measured from the first pass's silhouettes; height = the template's
background:
  detection_rate: 0.999
  per_camera: {}           # threshold overrides, e.g. {BW1: {diff: 9.0}, C1: {cd: 12.0}}
  background_frames: 40
  erode: 0                 # pixels peeled off each mask (the blur halo); 0 matches the model's own patch spill
  grey_shadows: true       # remove cast shadows from grey cameras' masks by their texture
  refine_passes: auto      # plate-free: fit the background again on the tracked body and track again, N times; auto = once without keypoints
  hull_prior: false        # plate-free without keypoints: narrow the cylinder to the visual hull of its masks
  floor_transfer: true     # plate-free: a never-uncovered pixel that sees the floor takes its background from the other cameras
  core_prior: true         # plate-free, no keypoints: leave out a narrow core, what moves and the hull, not the whole cylinder
  hidden_noise: auto       # plate-free: noise of never-uncovered pixels, from each camera's fill error, at most 4.0 x the others'
tracker:
  strategy: threads-simd   # a tracker strategy of `mmocap bench --help`; threads-simd is the fastest CPU one
  evaluations: 1500
  population: 20           # flat search (and the full-body refinement); null = pycma's default, 14 at 39 DOF
  search: flat             # flat (one search over all 39 parameters) | hierarchical (the body part by part: docs/tracking.md)
  optimizer: pso           # pso | cmaes (pycma, the paper's) | de | apf, in either search (docs/tracking.md)
  cmaes: {covariance: full, active: null, implementation: pycma}  # full | diagonal (sep-CMA-ES); active null = on when flat; numpy: diagonal's lean loop
  pso: {chi: 0.7298, c1: 2.05, c2: 2.05, velocity: 2.0}   # Clerc & Kennedy 2002; velocity limit in step sizes
  de: {f: 0.5, cr: 0.9}                                   # DE/rand/1/bin, Storn & Price 1997
  apf: {layers: 10, survival: 0.5}                        # annealed particle filter, Deutscher & Reid 2005
  hierarchy: 6-step        # hierarchical: 6-step | 12-step | a list of {joints: [...], share, sigma_scale, population}
  stage_population: 20     # hierarchical: population of stages that give none (cut to small budgets); null = pycma's default
  passes: 1                # hierarchical: times the hierarchy is run per frame
  refine: 0.0              # hierarchical: budget share of a final full-body stage
  hierarchy_evaluations: 1500  # hierarchical: most evaluations of the stages; a larger budget's rest refines the whole body
  prediction: 1.0          # share of the root's last move added to the next frame's start; 0 = the previous pose
  limb_restarts: 0         # draws per limb of the limb restarts after each frame's search (8 x this many evaluations); 0 = none
  previous_pass: true      # a refined pass also tries the previous pass's pose of each frame, whole and limb by limb (11 evaluations)
  sigma_translation: 0.02  # metres
  sigma_rotation: 0.06     # radians
  seed: 0
  keypoint_weight: null    # weight of the 2-D keypoint term (recordings with keypoints); null = 0.3 with keypoints
  init: null               # auto | ground-truth | rest; null = ground-truth for synthetic and humaneva, auto for recordings
output:
  folder: results/track/{sequence}
  mask_cache: true         # masks computed once per sequence and background settings, then read
  mask_cache_folder: null  # null = data/sequences/mask-cache (sequence.root/mask-cache); set it for a read-only root
