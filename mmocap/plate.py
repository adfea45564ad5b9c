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
- without keypoints: a first model fitted to all sampled frames finds what moves; each frame's
  foreground components, their convex hull filled (a standing trunk lies between moving arms and
  legs) and dilated, are the prior of a second fit; :data:`HULL_PASSES` such rounds.

An empty-scene image (``background/<camera>.png`` in a recording) replaces the estimate of the
mean but not of the noise, which comes from the recording the same way.
"""

from __future__ import annotations

import cv2
import numpy as np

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
#: Foreground components smaller than this share of the image are noise, not a person.
MIN_PERSON_AREA = 0.002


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


def hull_prior(mask: np.ndarray, margin: int) -> np.ndarray:
    """``(H, W) bool``: the filled convex hull of each large foreground component of ``mask``, dilated by ``margin``."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    prior = np.zeros(mask.shape, np.uint8)
    large = [k for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= MIN_PERSON_AREA * mask.size]
    if large:
        points = np.argwhere(np.isin(labels, large))[:, ::-1].astype(np.int32)
        cv2.fillConvexPoly(prior, cv2.convexHull(points), 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1, 2 * margin + 1))
    return cv2.dilate(prior, kernel).astype(bool)


def sample_frames(sequence, camera: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """``count`` frames spread evenly over the usable frames of one camera, read straight through.

    Returns the frame numbers ``(N,) int64`` and the images ``(N, H, W[, 3]) uint8``.
    """
    frames = sequence.frames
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


def background_frames(sequence, camera: int, settings) -> tuple[np.ndarray, np.ndarray]:
    """Frames of a recording and the pixels of each that are not background, for
    :func:`mmocap.background.fit_masked` (the method: the module docstring).

    Parameters
    ----------
    sequence : mmocap.datasets.video.VideoSequence
        Its ``keypoints`` and ``plate_image`` are used when it has them.
    camera : int
    settings : mmocap.config.BackgroundConfig
        ``background_frames`` frames are sampled; ``detection_rate`` fits the first, keypoint-free round.

    Returns
    -------
    frames : (N, H, W[, 3]) uint8
    exclude : (N, H, W) bool
    """
    from mmocap.background import HorprasertModel

    numbers, frames = sample_frames(sequence, camera, settings.background_frames)
    if len(frames) < 5:
        raise MmocapError(f"has {len(frames)} frames; a background needs at least 5 to be estimated without a plate",
                          source=sequence.name)
    shape = frames.shape[1:3]
    plate = sequence.plate_image(camera) if hasattr(sequence, "plate_image") else None
    if plate is not None:
        frames = np.concatenate([frames, np.repeat(plate[None], 3, axis=0)])  # the plate's pixels: never the person
    keypoints = sequence.keypoints
    if keypoints is not None:
        exclude = np.stack([person_prior(keypoints.people[int(n) - int(sequence.frames[0])][camera], keypoints.names, shape)
                            for n in numbers])
    else:
        exclude = np.zeros((len(numbers),) + shape, dtype=bool)
        margin = max(2, int(round(0.03 * max(shape))))
        for _ in range(HULL_PASSES):
            model = HorprasertModel.fit(frames, settings.detection_rate, exclude=_padded(exclude, len(frames)))
            exclude = np.stack([hull_prior(_opened(model.classify(frame)), margin) for frame in frames[: len(numbers)]])
    return frames, _padded(exclude, len(frames))


def _padded(exclude: np.ndarray, count: int) -> np.ndarray:
    """``exclude`` with rows of False added for the plate's copies at the end of the frames."""
    if len(exclude) == count:
        return exclude
    return np.concatenate([exclude, np.zeros((count - len(exclude),) + exclude.shape[1:], dtype=bool)])


def _opened(mask: np.ndarray) -> np.ndarray:
    """``mask`` opened with a 3 x 3 square: single noisy pixels gone."""
    return cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)).astype(bool)
