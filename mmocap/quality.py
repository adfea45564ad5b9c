"""How good a run is without ground truth: the fitted silhouettes against the masks, the fitted
joints against the 2-D keypoints, a check of each camera's calibration, and lost frames.

Per frame and camera, the fitted body's silhouette ``M`` and the mask ``F`` (the fitness
kernels' own counts) give the IoU ``|M∩F| / |M∪F|``, the precision ``|M∩F| / |M|`` (how much of
the body lies on foreground) and the recall ``|M∩F| / |F|`` (how much of the foreground the body
explains). Where the recording has keypoints, the 12 limb joints of the fitted body, projected
through each camera's lens, are compared with the subject's detected keypoints that the
triangulation kept (pixels of the calibrated image). A frame is **lost** when its mean IoU falls below :data:`LOST_IOU`, or its
keypoint distance above :data:`LOST_KEYPOINT_SHARE` of the subject's size in the image.

A body can also be wrong without being lost: on the masks of a subject who stays in place, a body
turned the wrong way may agree with them better than the true pose, so no IoU threshold tells a
lost run from poor masks. A run without keypoints whose mean IoU is below :data:`POOR_FIT_IOU` is
flagged as doubtful instead (:func:`cautions`): on the synthetic recordings every such run was a
gesture 18-565 mm off, and every walk was above it at 13-38 mm (``scripts/fit_doubt.py``). A refined
run's masks are fitted around its first pass's body and agree with it right or wrong, so its IoU
says less.

The calibration check triangulates the subject's keypoints from every camera but one and
reprojects them into that one: the median distance to its own detections is its offset, in
pixels of its calibrated image (a few pixels for a good calibration; tens for a camera that moved
or was calibrated with the wrong image size).
"""

from __future__ import annotations

import numpy as np

from mmocap.errors import MmocapError

#: A frame whose mean silhouette IoU is below this is lost.
LOST_IOU = 0.4
#: ... or whose mean keypoint distance exceeds this share of the subject's height in the image.
LOST_KEYPOINT_SHARE = 0.15
#: A run without keypoints whose mean IoU is below this is doubtful (the module docstring).
POOR_FIT_IOU = 0.6
#: A camera whose calibration offset exceeds this many pixels per 1000 pixels of its image
#: diagonal gets a warning (~22 px in a 1088 x 1920 image).
CALIBRATION_WARNING_PER_KILOPIXEL = 10.0


def limb_keypoints(observed: np.ndarray, model: str) -> np.ndarray:
    """``(C, 12, 3)`` the 12 limb joints' keypoints (``mmocap.keypoints.LIMB_JOINTS`` order) of ``observed (C, K, 3)``."""
    from mmocap.keypoints import LIMB_JOINTS, MODELS

    names = MODELS[model]
    return observed[:, [names.index(k) for k in LIMB_JOINTS.values()]]


def keypoint_distance(limbs: np.ndarray, cameras, observed: np.ndarray, model: str, scales: np.ndarray,
                      used: np.ndarray | None = None) -> tuple[float, float]:
    """Mean distance of the fitted body's 12 limb joints ``limbs (12, 3)`` (world metres, in
    ``mmocap.keypoints.LIMB_JOINTS`` order), projected through the lenses of ``cameras`` (the
    working images), to the detected keypoints ``observed (C, K, 3)``, and the subject's mean
    height in the images; both in pixels of the calibrated images (``scales (C,)``: calibrated
    pixels per working pixel); NaN where nothing was detected. With ``used (C, K) bool`` (the
    detections the triangulation kept: :func:`mmocap.keypoints.robust_triangulate`), only those
    count: a detection the other cameras disagree with (a bystander's arm, a swapped knee) says
    nothing about the fit, and one of them 300 px off would make a good frame look lost."""
    detected = limb_keypoints(observed, model)
    kept = np.ones(detected.shape[:2], dtype=bool) if used is None else limb_keypoints(used, model)
    distances, heights = [], []
    for cam, points, scale, agreed in zip(cameras, detected, scales, kept):
        seen = np.isfinite(points[:, 0]) & agreed
        if seen.sum() < 3:
            continue
        distances.append(scale * np.linalg.norm(cam.project(limbs[seen]) - points[seen, :2], axis=1))
        heights.append(scale * (points[seen, 1].max() - points[seen, 1].min()))
    if not distances:
        return float("nan"), float("nan")
    return float(np.mean(np.concatenate(distances))), float(np.mean(heights))


def is_lost(iou: float, keypoint_px: float, subject_px: float) -> bool:
    """The lost-frame rule of the module docstring."""
    far = np.isfinite(keypoint_px) and np.isfinite(subject_px) and keypoint_px > LOST_KEYPOINT_SHARE * subject_px
    return bool(iou < LOST_IOU or far)


def cautions(frames: int, lost_frames: int, iou_mean: float, keypoint_px_mean: float,
             first_pass_iou: float = float("nan")) -> list[str]:
    """What a run's summary should warn of, one line each: most frames lost, or (without keypoints
    to check the fit against) a mean IoU below :data:`POOR_FIT_IOU`; for a refined run
    (``background.refine_passes``), its first pass's mean IoU, ``first_pass_iou``: the refined masks
    are fitted around that pass's body and agree with it right or wrong."""
    if frames and lost_frames > frames / 2:
        # Most of a run lost is its inputs failing, not a figure to report: say where to look.
        return ["most frames are lost: the fitted body and the masks disagree; look at the masks (mmocap masks with the "
                "same --set options) and run.json's calibration_check_px. A recording without keypoints whose subject "
                "stays in place is the known case (docs/recordings.md)"]
    if frames and not np.isfinite(keypoint_px_mean) and first_pass_iou < POOR_FIT_IOU:
        return [f"the fit is doubtful: the first pass's body explained its masks poorly (mean IoU {first_pass_iou:.2f}, "
                f"under {POOR_FIT_IOU}), and the refined masks are fitted around it, right or wrong; there are no "
                "keypoints to check it against. Look at the fit (mmocap render), or add 2-D keypoints (docs/recordings.md)"]
    if frames and not np.isfinite(keypoint_px_mean) and not np.isfinite(first_pass_iou) and iou_mean < POOR_FIT_IOU:
        return [f"the fit is doubtful: the body explains the masks poorly (mean IoU {iou_mean:.2f}, under "
                f"{POOR_FIT_IOU}) and there are no keypoints to check it against; on poor masks a wrong pose can fit "
                "best. Look at the masks (mmocap masks) and the fit (mmocap render), or add 2-D keypoints "
                "(docs/recordings.md)"]
    return []


def calibration_check(sequence) -> dict[str, float] | None:
    """Each camera's calibration offset (pixels of its calibrated image, the module docstring), from
    the sequence's keypoints; None without keypoints or with fewer than four cameras (with three,
    a camera that is off moves the points the other two triangulate as much as its own)."""
    from mmocap.keypoints import max_error_px, reprojection_errors, robust_triangulate

    triangulated = sequence.triangulated() if hasattr(sequence, "triangulated") else None
    if triangulated is None or len(sequence.rig) < 4:
        return None
    observed = triangulated[1]
    cameras = list(sequence.rig)
    limit = max_error_px(sequence.rig)
    offsets = {}
    for c, cam in enumerate(cameras):
        others = [k for k in range(len(cameras)) if k != c]
        distances = []
        for frame in observed:
            points, _ = robust_triangulate(frame[others], [cameras[k] for k in others], limit)
            errors = reprojection_errors(points, frame[[c], :, :2], [cam])[0]
            distances.append(errors[np.isfinite(errors)])
        values = np.concatenate(distances)
        scale = sequence.calibrated_sizes[c][0] / cam.width
        offsets[cam.name] = float(np.median(values)) * scale if len(values) else float("nan")
    return offsets


def calibration_warnings(offsets: dict[str, float] | None, sequence) -> list[str]:
    """One line per camera whose offset exceeds :data:`CALIBRATION_WARNING_PER_KILOPIXEL`."""
    lines = []
    for name, offset in (offsets or {}).items():
        width, height = sequence.calibrated_sizes[sequence.rig.index(name)]
        limit = CALIBRATION_WARNING_PER_KILOPIXEL * float(np.hypot(width, height)) / 1000.0
        if np.isfinite(offset) and offset > limit:
            lines.append(f"calibration check: camera {name}'s keypoints are {offset:.0f} px from where the other cameras "
                         f"put them (over {limit:.0f} px); its calibration may be off")
    return lines


def summarise(rows: list[list[str]]) -> dict[str, float | int | None]:
    """The quality figures of a run from its ``quality.csv`` rows: mean and least IoU, mean
    precision and recall, mean keypoint distance, lost frames."""
    if not rows:
        raise MmocapError("no quality rows to summarise", source="quality.csv")
    table = np.array([[float(v) if v != "" else np.nan for v in row[1:6]] for row in rows])
    kp = table[:, 3][np.isfinite(table[:, 3])]
    return {
        "iou_mean": float(table[:, 0].mean()),
        "iou_min": float(table[:, 0].min()),
        "precision_mean": float(table[:, 1].mean()),
        "recall_mean": float(table[:, 2].mean()),
        "keypoint_px_mean": float(kp.mean()) if len(kp) else None,
        "lost_frames": int(table[:, 4].sum()),
    }
