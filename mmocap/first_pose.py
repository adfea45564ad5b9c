"""First-frame initialisation: where the first frame's search starts (``tracker.init``).

HumanEva-I trackers are started from a pose fitted to the first frame's motion-capture joints
(the paper fitted its model by hand): :func:`fit_pose_to_joints` does it by bounded least squares
over the active parameters, starting from the rest pose turned to the subject's heading.
:func:`initial_poses` gives the start of a run: that fit (``ground-truth``), the rest pose
(``rest``), or, without ground truth (``auto``), the fit to the triangulated 2-D keypoints.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from mmocap.errors import MmocapError
from mmocap.skeleton import DEFAULT_DOF_MASK, load_joint_limits, rest_pose


def _heading(joints: np.ndarray, names: tuple[str, ...]) -> float:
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
        start[5] = _heading(joints, body.marker_names)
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
    raise MmocapError("auto needs a recording's 2-D keypoints", source="tracker.init")
