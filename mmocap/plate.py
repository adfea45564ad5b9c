"""A background without an empty-scene plate: estimated from the recording itself.

The Horprasert model needs frames of the empty scene. A recording without them still shows most
of the background in most frames, but a person who never leaves (someone balancing on a force
platform, a subject gesturing on the spot) hides the same pixels in every frame, and a per-pixel
median or mean keeps the person there: the trunk and a standing leg then vanish from the masks.
So :func:`background_frames` samples frames across the recording and marks in each where the
person is (a *person prior*); :func:`mmocap.background.fit_masked` leaves those pixels out of
every statistic, fits the noise away from the person and fills the pixels never uncovered from
their surroundings. The prior:

- with 2-D keypoints: every detected person's skeleton (bones between the keypoints, the torso
  filled, a disc at the head), drawn as thick as a limb and dilated by a tenth of the person's
  height for clothing, hair and blur. Bystanders are detected people too, so they are left out of
  the background as well;
- without keypoints: what differs from the per-pixel median of the sampled frames by more than
  :data:`MOTION_SIGMAS` times the image's robust noise level is what moves (a person who stays
  is in the median, but their arms or steps are not); the visual hull of each frame's moving
  parts (:func:`mmocap.hull.visual_hull`) places the person on the floor, and a standing
  cylinder there (:data:`CYLINDER_RADIUS`, up to :data:`CYLINDER_HEIGHT`), seen by each camera,
  is the prior of a Horprasert fit, whose foreground places the person again; :data:`HULL_PASSES`
  such rounds. With ``background.core_prior`` (the default), the prior fitted at last keeps of the
  cylinder a narrow standing core and what moves in each frame (:func:`core_exclusions`), and what
  the cylinder round's masks hold in every camera that sees it (:func:`hull_exclusions`: an arm
  held out in most frames, which does not move): a person who stays holds their trunk and legs in the
  core, and the room between it and the cylinder's wall is seen, not guessed. With
  ``background.hull_prior``, instead, a last round narrows the cylinder to the visual hull of its
  masks (:func:`hull_exclusions`: the points inside the cylinder that all cameras but a third see
  as foreground, as each camera sees them, dilated by :data:`TRACKED_MARGIN` of their height). A
  frame whose hull is empty takes the place of the nearest frame that has one; a recording where
  the person never moves at all leaves no cue, and is then fitted as if the person were
  background. The places of the last round also bound the subject (:func:`subject_floor_region`):
  foreground outside a wider standing cylinder there is not the subject's;
- a first pass's tracked body (:class:`TrackedBody`, ``background.refine_passes``): the body's
  silhouette in each sampled frame, dilated by :data:`TRACKED_MARGIN` of its height, as
  tight as the person. Its pixels that no sampled frame uncovers (:func:`certain_foreground`,
  the trunk of someone who stays) were the person in every frame; they are foreground in every
  mask, as a filled-in guess of their background would hide them. Without keypoints, the
  foreground that the first pass's own background finds in a sampled frame, where it does not in
  most of them (:func:`first_pass_moving`: what moves, such as an arm the tracked body missed),
  is left out too: otherwise the refined background learns the true arm as background wherever
  the first pass's body was wrong, and the second pass follows the wrong one.

An empty-scene image (``background/<camera>.png`` in a recording) replaces the estimate of the
mean but not of the noise, which comes from the recording the same way.
"""

from __future__ import annotations

import threading

import cv2
import numpy as np

from mmocap.background import MIN_UNCOVERED
from mmocap.errors import MmocapError

#: Bones of the person prior, by keypoint name (those a layout lacks are skipped).
BONES = (
    ("LShoulder", "LElbow"), ("LElbow", "LWrist"), ("RShoulder", "RElbow"), ("RElbow", "RWrist"),
    ("LHip", "LKnee"), ("LKnee", "LAnkle"), ("RHip", "RKnee"), ("RKnee", "RAnkle"),
    ("LShoulder", "RShoulder"), ("LHip", "RHip"), ("LShoulder", "LHip"), ("RShoulder", "RHip"),
    ("Neck", "Head"), ("Neck", "Nose"), ("LAnkle", "LHeel"), ("LAnkle", "LBigToe"), ("RAnkle", "RHeel"),
    ("RAnkle", "RBigToe"), ("LHeel", "LBigToe"), ("RHeel", "RBigToe"),
)
_TORSO = ("LShoulder", "RShoulder", "RHip", "LHip")
_HEAD = ("Head", "Nose", "LEar", "REar", "LEye", "REye")
#: Bone thickness and dilation as fractions of a person's height in the image.
LIMB_WIDTH, MARGIN = 0.09, 0.10
#: Rounds of the keypoint-free prior.
HULL_PASSES = 2
#: The keypoint-free prior's standing cylinder: radius and height (metres).
CYLINDER_RADIUS, CYLINDER_HEIGHT = 0.55, 2.2
#: The subject's region without keypoints (:func:`subject_floor_region`): a standing cylinder this
#: wide and high (metres) at the subject's place: an arm stretched sideways, and the place's error.
SUBJECT_RADIUS, SUBJECT_HEIGHT = 1.2, 2.4
#: Grid step (metres) of the keypoint-free prior's visual hull: coarse, it only places the person.
LOCATION_STEP = 0.1
#: The tracked-body prior: a first pass's silhouette dilated by this fraction of its height in the
#: image (the first pass's own error), and eroded back by as much where it marks certain foreground.
TRACKED_MARGIN = 0.02
#: A pixel moves when it differs from the frames' median by this many robust noise deviations
#: (and by at least MOTION_FLOOR grey levels).
MOTION_SIGMAS, MOTION_FLOOR = 6.0, 12.0


def person_prior(people: np.ndarray, names: tuple[str, ...], shape: tuple[int, int], margin: float = MARGIN) -> np.ndarray:
    """``(H, W) bool``: where the detected ``people (P, K, 3)`` (u, v, confidence; NaN where unseen)
    are: their skeletons dilated by ``margin`` of the tallest one's height."""
    prior = np.zeros(shape, np.uint8)
    index = {name: i for i, name in enumerate(names)}
    for person in people:
        seen = np.isfinite(person[:, 0])
        if seen.sum() < 2:
            continue
        points = person[:, :2]
        span = points[seen, 1].max() - points[seen, 1].min()
        height = max(span, 0.5 * (points[seen, 0].max() - points[seen, 0].min()), 8.0)
        width = max(2, int(round(LIMB_WIDTH * height)))
        for a, b in BONES:
            if a in index and b in index and seen[index[a]] and seen[index[b]]:
                p, q = points[index[a]], points[index[b]]
                cv2.line(prior, (int(round(p[0])), int(round(p[1]))), (int(round(q[0])), int(round(q[1]))), 1, width)
        torso = [points[index[n]] for n in _TORSO if n in index and seen[index[n]]]
        if len(torso) >= 3:
            cv2.fillConvexPoly(prior, np.round(np.array(torso)).astype(np.int32), 1)
        for name in _HEAD:
            if name in index and seen[index[name]]:
                centre = points[index[name]]
                cv2.circle(prior, (int(round(centre[0])), int(round(centre[1]))), max(2, int(0.07 * height)), 1, -1)
        for i in np.flatnonzero(seen):  # keypoints of layouts whose bones are not listed
            cv2.circle(prior, (int(round(points[i, 0])), int(round(points[i, 1]))), width // 2 + 1, 1, -1)
    if not prior.any():
        return prior.astype(bool)
    tallest = max((np.nanmax(p[:, 1]) - np.nanmin(p[:, 1]) for p in people if np.isfinite(p[:, 1]).sum() >= 2), default=8.0)
    radius = max(1, int(round(margin * max(tallest, 8.0))))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return cv2.dilate(prior, kernel).astype(bool)


def cylinder_prior(centre: np.ndarray, camera, shape: tuple[int, int], radius: float = CYLINDER_RADIUS,
                   height: float = CYLINDER_HEIGHT) -> np.ndarray:
    """``(H, W) bool``: a standing cylinder at ``centre (2,)`` on the floor (metres), as ``camera`` sees
    it through its lens (the convex hull of points on its surface)."""
    angles = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    heights = np.linspace(0.0, height, 8)
    ring = np.stack([centre[0] + radius * np.cos(angles), centre[1] + radius * np.sin(angles)], axis=1)
    points = np.concatenate([np.column_stack([ring, np.full(len(ring), z)]) for z in heights])
    uv = camera.project(points)
    uv = uv[np.all(np.isfinite(uv), axis=1)]
    prior = np.zeros(shape, np.uint8)
    if len(uv) >= 3:
        clipped = np.clip(np.round(uv), -4 * max(shape), 4 * max(shape)).astype(np.int32)
        cv2.fillConvexPoly(prior, cv2.convexHull(clipped), 1)
    return prior.astype(bool)


def person_locations(masks: np.ndarray, cameras) -> np.ndarray | None:
    """``(N, 2)`` the person's place on the floor (metres) in each of N frames, from the raw-image
    masks ``(N, C, H, W)`` of every camera: the centre of their visual hull, or that of the nearest
    frame that has one; None when no frame has one."""
    from mmocap.hull import visual_hull

    centres = np.full((len(masks), 2), np.nan)
    for n, frame_masks in enumerate(masks):
        points = visual_hull(frame_masks, cameras, step=LOCATION_STEP, misses=max(1, len(cameras) // 3), distort=True)
        if len(points):
            centres[n] = np.median(points[:, :2], axis=0)
    known = np.flatnonzero(np.isfinite(centres[:, 0]))
    if len(known) == 0:
        return None
    nearest = known[np.argmin(np.abs(np.arange(len(masks))[:, None] - known[None]), axis=1)]
    return centres[nearest]


class TrackedBody:
    """Where a first pass of the tracker put the body: the plate-free background's tightest prior.

    Parameters
    ----------
    body : mmocap.body.BodyModel
        The body the pass fitted.
    cameras : list of Camera
        The sequence's cameras at the working resolution (raw images, with their distortion).
    frames : (F,) int64
        The frame numbers the pass tracked, increasing.
    poses : (F, 51) float64
    """

    def __init__(self, body, cameras, frames: np.ndarray, poses: np.ndarray):
        from mmocap.camera import CameraRig
        from mmocap.kernels.base import Scene

        self.body, self.cameras = body, list(cameras)
        self.frames, self.poses = np.asarray(frames, np.int64), np.asarray(poses, np.float64)
        # One scene per camera, built once: masks are computed on threads, a camera at a time.
        self._scenes = [Scene.from_body(body, list(CameraRig((cam,)).on_canvas())) for cam in self.cameras]
        self._rows = {int(f): i for i, f in enumerate(self.frames)}

    @property
    def digest(self) -> str:
        """16 hex digits of the frames and poses (masks made from another first pass are others)."""
        import hashlib

        digest = hashlib.sha256(self.frames.tobytes())
        digest.update(np.ascontiguousarray(self.poses).tobytes())
        digest.update(str(self.body.n_vertices).encode())
        return digest.hexdigest()[:16]

    def pose(self, frame_number: int) -> np.ndarray | None:
        """``(51,) float64``: the pass's pose of the frame; None where it has none."""
        row = self._rows.get(int(frame_number))
        return None if row is None else self.poses[row].copy()

    def silhouette(self, camera: int, frame_number: int) -> np.ndarray | None:
        """``(H, W) bool``: the tracked body in the camera's raw image; None where the pass has no pose."""
        from mmocap.body_image import silhouettes

        row = self._rows.get(int(frame_number))
        if row is None:
            return None
        cam = self.cameras[camera]
        return silhouettes(self.body, [cam], self.poses[row], self._scenes[camera])[0, : cam.height, : cam.width]

    def region(self, camera: int, frame_number: int, margin: float) -> np.ndarray | None:
        """The tracked body's silhouette dilated by ``margin`` of its height; None where there is none."""
        silhouette = self.silhouette(camera, frame_number)
        return None if silhouette is None else dilated(silhouette, margin_radius(silhouette, margin))


def margin_radius(silhouette: np.ndarray, margin: float) -> int:
    """``margin`` of the height (pixel rows) that ``silhouette`` spans, at least one pixel."""
    rows = np.flatnonzero(silhouette.any(axis=1))
    return max(1, int(round(margin * (rows[-1] - rows[0] + 1)))) if len(rows) else 1


def dilated(mask: np.ndarray, radius: int) -> np.ndarray:
    """``mask`` grown by a disc of ``radius`` pixels."""
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)


def dilated_priors(silhouettes) -> tuple[np.ndarray, int]:
    """``silhouettes`` (N of ``(H, W) bool``) each dilated by :data:`TRACKED_MARGIN` of their
    median height, as ``(N, H, W) bool``, and that radius in pixels (empty ones left out of the
    median; 1 when all are empty)."""
    spans = [margin_radius(s, TRACKED_MARGIN) for s in silhouettes if s.any()]
    radius = int(np.median(spans)) if spans else 1
    return np.stack([dilated(s, radius) for s in silhouettes]), radius


def certain_foreground(exclude: np.ndarray, radius: int) -> np.ndarray:
    """``(H, W) bool``: the pixels ``exclude (N, H, W)`` hides in all but fewer than
    :data:`mmocap.background.MIN_UNCOVERED` frames, eroded by ``radius`` (the prior's own dilation):
    where the person was in every sampled frame."""
    hidden = ((~exclude).sum(axis=0) < MIN_UNCOVERED).astype(np.uint8)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return cv2.erode(hidden, kernel).astype(bool)


def sample_frames(sequence, camera: int, count: int, among: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``count`` frames spread evenly over the usable frames of one camera (or over the frame
    numbers ``among``), read straight through.

    Returns the frame numbers ``(N,) int64`` and the images ``(N, H, W[, 3]) uint8``.
    """
    frames = sequence.frames if among is None else np.asarray(among, np.int64)
    picks = np.unique(np.round(np.linspace(0, len(frames) - 1, min(count, len(frames)))).astype(np.int64))
    wanted = {sequence.video_index(camera, int(frames[i])): int(frames[i]) for i in picks}
    first = min(wanted)
    images = []
    reader = sequence.read_video(camera, first)
    try:
        for index, image in enumerate(reader, start=first):
            if index in wanted:
                images.append(image)
            if index >= max(wanted):
                break
    finally:
        reader.close()
    return frames[picks], np.stack(images)


def background_frames(sequence, camera: int, settings) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Frames of a recording and the pixels of each that are not background, for
    :func:`mmocap.background.fit_masked` (the method: the module docstring).

    Parameters
    ----------
    sequence : mmocap.datasets.video.VideoSequence
        Its ``tracked_body``, ``keypoints`` and ``plate_image`` are used when it has them (the
        first of the two priors it has).
    camera : int
    settings : mmocap.config.BackgroundConfig
        ``background_frames`` frames are sampled; ``detection_rate`` fits the first, keypoint-free round.

    Returns
    -------
    frames : (N, H, W[, 3]) uint8
    exclude : (N, H, W) bool
    certain : (H, W) bool or None
        With a tracked body, the pixels that are the person in every frame
        (:func:`certain_foreground`); None otherwise.
    """
    tracked = getattr(sequence, "tracked_body", None)
    among = None if tracked is None else tracked.frames
    numbers, frames = sample_frames(sequence, camera, settings.background_frames, among)
    if len(frames) < 5:
        raise MmocapError(f"has {len(frames)} frames; a background needs at least 5 to be estimated without a plate",
                          source=sequence.name)
    shape = frames.shape[1:3]
    plate = sequence.plate_image(camera) if hasattr(sequence, "plate_image") else None
    if plate is not None:
        frames = np.concatenate([frames, np.repeat(plate[None], 3, axis=0)])  # the plate's pixels: never the person
    keypoints = sequence.keypoints
    certain = None
    if tracked is not None:
        exclude, radius = dilated_priors([tracked.silhouette(camera, int(n)) for n in numbers])
        certain = certain_foreground(exclude, radius)
        if keypoints is None:  # what the first pass saw move and its body missed is not background either
            exclude = exclude | first_pass_moving(sequence, camera, frames[: len(numbers)], settings)
    elif keypoints is not None:
        exclude = np.stack([person_prior(keypoints.people[int(n) - int(sequence.frames[0])][camera], keypoints.names, shape)
                            for n in numbers])
    else:
        exclude = _cylinder_exclusion(sequence, camera, numbers, settings)
    return frames, _padded(exclude, len(frames)), certain


def fit_inputs(sequence, camera: int, settings):
    """What one camera's plate-free fit takes: :func:`background_frames`' ``(frames, exclude,
    certain)`` and, with ``background.floor_transfer``, the hidden floor as the other cameras see
    it (:func:`mmocap.floor_transfer.transfer_backgrounds`; else None). The transfer needs every
    camera's background, so with it every camera's inputs are made at once, once per sequence,
    settings and prior, and each camera's handed out once (the frames are large)."""
    if not settings.floor_transfer:
        return (*background_frames(sequence, camera, settings), None)
    tracked = getattr(sequence, "tracked_body", None)
    key = (settings.model_dump_json(), None if tracked is None else tracked.digest)
    lock = sequence.__dict__.setdefault("_transfer_lock", threading.Lock())
    with lock:
        made = sequence.__dict__.setdefault("_fit_inputs", {})
        if camera not in made.get(key, {}):
            made[key] = _all_fit_inputs(sequence, settings)
        return made[key].pop(camera)


def _all_fit_inputs(sequence, settings) -> dict:
    """Camera index -> ``(frames, exclude, certain, transfer)`` of every camera (:func:`fit_inputs`);
    a camera with a plate gives its plate's background to the others and takes no transfer."""
    from mmocap.background import _as_frames, known_noise, masked_moments
    from mmocap.floor_transfer import transfer_backgrounds

    inputs, means, knowns, noises = {}, [], [], []
    for c, cam in enumerate(sequence.rig):
        if sequence.has_plate(c):
            frames = _as_frames(sequence.background_images(cam.name)[: settings.background_frames], cam.name)
            keep = np.ones(frames.shape[:3], dtype=bool)
        else:
            inputs[c] = background_frames(sequence, c, settings)
            frames, keep = _as_frames(inputs[c][0], cam.name), ~inputs[c][1]
        mean, var = masked_moments(frames, keep)
        known = keep.sum(axis=0) >= MIN_UNCOVERED
        means.append(mean)
        knowns.append(known)
        noises.append(known_noise(var, known) if known.any() else 0.0)
    transfers = transfer_backgrounds(list(sequence.rig), means, knowns, noises)
    return {c: (*parts, transfers[c]) for c, parts in inputs.items()}


def _cylinder_exclusion(sequence, camera: int, numbers: np.ndarray, settings) -> np.ndarray:
    """The keypoint-free prior of one camera's sampled frames (the module docstring): every camera's
    frames are needed, since the person is placed by the visual hull of all of them; computed once
    per sequence and settings (the cameras' extractors are fitted on threads at once)."""
    key = ("cylinder prior", settings.background_frames, settings.detection_rate, settings.hull_prior, settings.core_prior,
           settings.hidden_noise)
    lock = sequence.__dict__.setdefault("_plate_lock", threading.Lock())
    with lock:
        known = sequence.__dict__.setdefault("_plate_priors", {})
        if key not in known:
            known[key] = _all_cylinder_exclusions(sequence, settings)
        sequence.__dict__["_subject_floor"] = known[key][1]
    return known[key][0][camera]


#: A pixel that the first pass's masks hold in more than this share of the sampled frames is static
#: there (a fill's error, or the person who stays, whom the tracked body covers): not moving.
MOVING_SHARE = 0.5


def first_pass_moving(sequence, camera: int, frames: np.ndarray, settings) -> np.ndarray:
    """``(N, H, W) bool``: where the keypoint-free first pass's background finds foreground in
    ``frames`` that it does not find in most of them (what moves: an arm the tracked body missed).
    Its hidden pixels are filled without the floor transfer: that changes what stays in every
    frame, not what moves, and would need every camera's first-pass background here."""
    from mmocap.background import HorprasertModel

    numbers, samples = sample_frames(sequence, camera, settings.background_frames)
    prior = _cylinder_exclusion(sequence, camera, numbers, settings)
    model = HorprasertModel.fit(samples, settings.detection_rate, exclude=prior, hidden_noise=settings.hidden_noise)
    masks = np.stack([_opened(model.classify(frame)) for frame in frames])
    return masks & ~(masks.mean(axis=0) > MOVING_SHARE)


def subject_floor_region(sequence, camera: int, frame_number: int) -> np.ndarray | None:
    """Without keypoints, where the subject may be in a camera's raw image at a frame, ``(H, W)
    bool``: a standing cylinder of :data:`SUBJECT_RADIUS` at the subject's place on the floor, as the
    keypoint-free prior placed it in the sampled frames (linearly between them). Foreground outside
    it (a bystander, a light) is not the subject. None before the prior is computed, or when it
    placed nobody."""
    track = sequence.__dict__.get("_subject_floor")
    if track is None:
        return None
    numbers, centres = track
    centre = np.array([np.interp(frame_number, numbers, centres[:, axis]) for axis in (0, 1)])
    cam = sequence.rig[camera]
    return cylinder_prior(centre, cam, (cam.height, cam.width), SUBJECT_RADIUS, SUBJECT_HEIGHT)


def _all_cylinder_exclusions(sequence, settings) -> tuple[list[np.ndarray], tuple[np.ndarray, np.ndarray] | None]:
    """Every camera's keypoint-free prior, and the subject's place on the floor ``(numbers (N,),
    centres (N, 2))`` in the sampled frames (None when no frame placed the subject)."""
    cameras = list(sequence.rig)
    picked = [sample_frames(sequence, c, settings.background_frames) for c in range(len(cameras))]
    numbers, samples = picked[0][0], [images for _, images in picked]
    excludes = [np.zeros(frames.shape[:3], dtype=bool) for frames in samples]
    moving = masks = [motion_masks(frames) for frames in samples]
    for _ in range(HULL_PASSES):
        centres = person_locations(np.array(masks).transpose(1, 0, 2, 3), cameras)
        if centres is None:
            break
        excludes, masks = _cylinder_round(samples, centres, cameras, settings)
    if centres is not None:
        centres = person_locations(np.array(masks).transpose(1, 0, 2, 3), cameras)  # placed by the last round's masks
    if settings.hull_prior and centres is not None:
        excludes = hull_exclusions(masks, centres, cameras)
    elif settings.core_prior and centres is not None:
        # What the whole cylinder's masks at the last places hold in every camera that sees it (an
        # arm held out in most frames, which the motion misses) is the person's too. Every camera:
        # the fill's false foreground in the room behind the subject lies on different rays in
        # each, and a hull of all cameras but a third kept enough of it out of the background to
        # leave the masks' precision at 0.60 against 0.72 (docs/recordings.md, "The hull of every
        # camera").
        hulls = hull_exclusions(_cylinder_round(samples, centres, cameras, settings)[1], centres, cameras,
                                every_camera=True)
        excludes = [core | hull for core, hull in zip(core_exclusions(moving, centres, cameras), hulls)]
    return excludes, None if centres is None else (numbers, centres)


def _cylinder_round(samples: list[np.ndarray], centres: np.ndarray, cameras, settings) -> tuple[list, list]:
    """One round of the keypoint-free prior: each camera's ``(N, H, W) bool`` standing cylinders at
    ``centres (N, 2)`` and the masks of a Horprasert fit that leaves them out, of its ``samples``."""
    from mmocap.background import HorprasertModel

    excludes, masks = [], []
    for cam, frames in zip(cameras, samples):
        exclude = np.stack([cylinder_prior(centre, cam, frames.shape[1:3]) for centre in centres])
        model = HorprasertModel.fit(frames, settings.detection_rate, exclude=exclude, hidden_noise=settings.hidden_noise)
        excludes.append(exclude)
        masks.append(np.stack([_opened(model.classify(frame)) for frame in frames]))
    return excludes, masks


#: :func:`core_exclusions`: the radius (metres) of the standing core that holds the trunk, head and
#: legs of a person standing at their place, and the dilation of what moves, as a share of the
#: cylinder's height in the image (3 pixels in a 360-row synthetic camera).
CORE_RADIUS, MOVING_MARGIN = 0.3, 0.012


def core_exclusions(moving: list[np.ndarray], centres: np.ndarray, cameras) -> list[np.ndarray]:
    """Each camera's ``(N, H, W) bool`` person prior from a narrow standing core and what moves:
    in each of the N frames, a standing cylinder of :data:`CORE_RADIUS` at ``centres (N, 2)``, and
    the camera's ``moving (N, H, W) bool`` (:func:`motion_masks`) inside the standing cylinder there,
    dilated by :data:`MOVING_MARGIN` of the cylinder's height in the image.

    Why: the whole cylinder is about five times the area of a person who stays, so most of what it
    hides is room that no sampled frame uncovers and the fill guesses (a dark curtain behind the
    subject filled in with the wall beside it is false foreground in every frame). A person who
    stays keeps their trunk and legs inside the core; what leaves it (an arm) moves, and the frames
    where it is elsewhere show its background. An arm held out in most of the frames does not
    move; the keypoint-free prior adds the visual hull of the cylinder round's masks for it
    (:func:`_all_cylinder_exclusions`)."""
    priors = []
    for moves, cam in zip(moving, cameras):
        shape = moves.shape[1:]
        prior = np.zeros(moves.shape, dtype=bool)
        for n, centre in enumerate(centres):
            wide = cylinder_prior(centre, cam, shape)
            near = dilated(moves[n], margin_radius(wide, MOVING_MARGIN)) & wide
            prior[n] = cylinder_prior(centre, cam, shape, CORE_RADIUS) | near
        priors.append(prior)
    return priors


#: Grid step (metres) of :func:`hull_exclusions`, and the share of the cameras a hull point may miss.
HULL_PRIOR_STEP, HULL_PRIOR_MISSING = 0.04, 1 / 3


def hull_exclusions(masks: list[np.ndarray], centres: np.ndarray, cameras, every_camera: bool = False) -> list[np.ndarray]:
    """Each camera's ``(N, H, W) bool`` person prior from the visual hull of ``masks``, each
    camera's ``(N, H, W) bool`` (raw images): in each of the N frames, the grid points within the
    cylinder at ``centres (N, 2)`` that the masks of all cameras but :data:`HULL_PRIOR_MISSING` of
    them hold (``every_camera``: of every camera whose image holds the point, two at least), as
    each camera sees them (their gaps closed), dilated by :data:`TRACKED_MARGIN` of the prior's
    height."""
    needed = len(cameras) - max(1, int(len(cameras) * HULL_PRIOR_MISSING))
    across = np.arange(-CYLINDER_RADIUS, CYLINDER_RADIUS + 1e-9, HULL_PRIOR_STEP)
    up = np.arange(0.0, CYLINDER_HEIGHT + 1e-9, HULL_PRIOR_STEP)
    offsets = np.stack(np.meshgrid(across, across, up, indexing="ij"), axis=-1).reshape(-1, 3)
    priors = [np.zeros(m.shape, dtype=bool) for m in masks]
    for n, centre in enumerate(centres):
        grid = offsets + [centre[0], centre[1], 0.0]
        pixels, inside, seeing = [], np.zeros(len(grid), dtype=np.int64), np.zeros(len(grid), dtype=np.int64)
        for c, cam in enumerate(cameras):
            uv = np.floor(cam.project(grid) + 0.5)
            with np.errstate(invalid="ignore"):
                seen = (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
            hit = np.zeros(len(grid), dtype=bool)
            hit[seen] = masks[c][n][uv[seen, 1].astype(np.int64), uv[seen, 0].astype(np.int64)]
            inside += hit
            seeing += seen
            pixels.append((uv, seen))
        kept = (inside == seeing) & (seeing >= 2) if every_camera else inside >= needed
        for c, cam in enumerate(cameras):
            uv, seen = pixels[c]
            points = np.zeros((cam.height, cam.width), np.uint8)
            points[uv[kept & seen, 1].astype(np.int64), uv[kept & seen, 0].astype(np.int64)] = 1
            # One grid step as the camera sees it there: the gaps between the points closed.
            ends = cam.project(np.array([[centre[0], centre[1], 1.0], [centre[0] + HULL_PRIOR_STEP, centre[1], 1.0]]))
            gap = int(np.ceil(np.nan_to_num(np.linalg.norm(ends[1] - ends[0]), nan=1.0))) + 1
            kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * gap + 1, 2 * gap + 1))
            priors[c][n] = cv2.morphologyEx(points, cv2.MORPH_CLOSE, kernel).astype(bool)
    return [dilated_priors(prior)[0] for prior in priors]


def motion_masks(frames: np.ndarray) -> np.ndarray:
    """``(N, H, W) bool``: the pixels of each of ``frames (N, H, W[, 3]) uint8`` that differ from
    the frames' per-pixel median by more than :data:`MOTION_SIGMAS` robust noise deviations."""
    values = frames.astype(np.int16).reshape(frames.shape[:3] + (-1,))
    median = np.median(values, axis=0)
    difference = np.abs(values - median).max(axis=3)
    sigma = 1.4826 * float(np.median(difference))
    moving = difference > max(MOTION_SIGMAS * sigma, MOTION_FLOOR)
    return np.stack([_opened(mask) for mask in moving])


def _padded(exclude: np.ndarray, count: int) -> np.ndarray:
    """``exclude`` with rows of False added for the plate's copies at the end of the frames."""
    if len(exclude) == count:
        return exclude
    return np.concatenate([exclude, np.zeros((count - len(exclude),) + exclude.shape[1:], dtype=bool)])


def _opened(mask: np.ndarray) -> np.ndarray:
    """``mask`` opened with a 3 x 3 square: single noisy pixels gone."""
    return cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)).astype(bool)
