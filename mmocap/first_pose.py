"""First-frame initialisation: where the first frame's search starts (``tracker.init``).

HumanEva-I trackers are started from a pose fitted to the first frame's motion-capture joints
(the paper fitted its model by hand): :func:`fit_pose_to_joints` does it by bounded least squares
over the active parameters, starting from the rest pose turned to the subject's heading.
:func:`initial_poses` gives the start of a run: that fit (``ground-truth``), the rest pose
(``rest``), or, without ground truth (``auto``), the fit to the triangulated 2-D keypoints, or,
without keypoints either, a refined run's previous pass's pose of the frame, or else the rest
pose at the silhouettes' visual hull in :data:`HEADINGS` headings, which the tracker keeps for a
few frames before it chooses one (front and back look alike in silhouettes).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from mmocap.errors import MmocapError
from mmocap.hull import visual_hull
from mmocap.skeleton import DEFAULT_DOF_MASK, load_joint_limits, rest_pose


def hip_heading(joints: np.ndarray, names: tuple[str, ...]) -> float:
    """Rotation about Z that turns the rest pose's hip line (+X: left hip) into the given one."""
    left, right = joints[names.index("lhip")], joints[names.index("rhip")]
    across = left - right
    return float(np.arctan2(across[1], across[0]))


def fit_pose_to_joints(body, joints: np.ndarray) -> np.ndarray:
    """Fit the body's 15 markers to 3-D joint positions.

    Parameters
    ----------
    body : BodyModel
        Supplies ``markers(poses)`` and the rest pivots.
    joints : (15, 3) float64
        Target positions in metres, in ``body.marker_names`` order; NaN rows are ignored.

    Returns
    -------
    (51,) float64
        A pose inside the joint limits, masked parameters at 0.
    """
    joints = np.asarray(joints, dtype=np.float64)
    if joints.shape != (len(body.marker_names), 3):
        raise MmocapError(f"must have shape ({len(body.marker_names)}, 3), got {joints.shape}", source="joints")
    known = np.all(np.isfinite(joints), axis=1)
    if known.sum() < 4:
        raise MmocapError("at least 4 known joints are needed to fit the first pose", source="joints")
    limits = load_joint_limits()
    start = rest_pose(joints[body.marker_names.index("pelvis")] if known[0] else np.nanmean(joints, axis=0))
    if known[body.marker_names.index("lhip")] and known[body.marker_names.index("rhip")]:
        start[5] = hip_heading(joints, body.marker_names)
    active = DEFAULT_DOF_MASK
    lower, upper = limits.lower[active], limits.upper[active]
    x0 = np.clip(start[active], lower + 1e-9, upper - 1e-9)

    def residuals(x: np.ndarray) -> np.ndarray:
        pose = start.copy()
        pose[active] = x
        return (body.markers(pose[None])[0][known] - joints[known]).ravel()

    result = least_squares(residuals, x0, bounds=(lower, upper), x_scale=0.1, max_nfev=200)
    pose = start.copy()
    pose[active] = result.x
    return pose


def initial_poses(inputs, evaluator=None) -> np.ndarray:
    """The first frame's start hypotheses, ``(H, 51) float64``, for ``tracker.init``.

    Parameters
    ----------
    inputs : mmocap.inputs.RunInputs
    evaluator : FitnessEvaluator, optional
        The run's fitness (unused by the starts that need no images).

    Raises
    ------
    MmocapError
        Naming ``tracker.init`` when the start it asks for cannot be made.
    """
    config, sequence, body = inputs.config, inputs.sequence, inputs.body
    index = int(inputs.indices[0])
    if config.tracker.init == "ground-truth":
        if not sequence.valid[index]:
            raise MmocapError(
                f"frame {int(sequence.frames[index])} has no ground truth to fit the first pose to; "
                "start at a frame with ground truth or set tracker.init=auto (or rest)",
                source="tracker.init",
            )
        return fit_pose_to_joints(body, sequence.joints[index])[None]
    if config.tracker.init == "rest":
        return rest_pose(body.rest_pivots[0])[None]
    triangulated = sequence.triangulated() if hasattr(sequence, "triangulated") else None
    if triangulated is not None:
        return keypoint_start(body, sequence, triangulated[0], index)[None]
    tracked = getattr(sequence, "tracked_body", None)
    start = None if tracked is None else tracked.pose(int(sequence.frames[index]))
    if start is not None:  # a refined run: its previous pass's pose is one more hypothesis
        return np.concatenate([start[None], hull_starts(inputs)])
    return hull_starts(inputs)


#: Headings (radians about Z) of the keypoint-free start's hypotheses.
HEADINGS = np.radians(np.arange(0.0, 360.0, 45.0))


def keypoint_start(body, sequence, points: np.ndarray, index: int) -> np.ndarray:
    """The first pose fitted to the triangulated limb keypoints of frame ``index`` (or of the nearest
    frame with at least 8 of the 12), ``(51,) float64``."""
    from mmocap.keypoints import humaneva_joints

    joints = humaneva_joints(points, sequence.keypoints.model)
    counts = np.isfinite(joints[:, :, 0]).sum(axis=1)
    usable = np.flatnonzero(counts >= 8)
    if len(usable) == 0:
        raise MmocapError("no frame has 8 of the 12 limb joints triangulated from the keypoints; set tracker.init=rest "
                          "or check the keypoints", source="tracker.init")
    nearest = usable[np.argmin(np.abs(usable - index))]
    return fit_pose_to_joints(body, joints[nearest])


def hull_starts(inputs) -> np.ndarray:
    """The keypoint-free start: the rest pose standing at the first frame's visual hull, one per
    heading of :data:`HEADINGS`, ``(H, 51) float64``."""
    frame = int(inputs.frame_numbers[0])
    _, masks = next(inputs.masks.iter_masks(frame, frame))
    points = visual_hull(masks, list(inputs.rig))
    if len(points) < 10:
        raise MmocapError(f"the silhouettes of frame {frame} meet nowhere in the capture volume (no visual hull); "
                          "check the calibration and the masks (mmocap masks), or set tracker.init=rest",
                          source="tracker.init")
    # The hull's horizontal centre; the Root at its rest height above the floor (feet on z = 0).
    root = np.array([*np.median(points[:, :2], axis=0), inputs.body.rest_pivots[0, 2]])
    starts = np.repeat(rest_pose(root)[None], len(HEADINGS), axis=0)
    starts[:, 5] = HEADINGS
    return starts
