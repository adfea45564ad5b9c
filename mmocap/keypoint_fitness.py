"""The silhouette fitness with a 2-D keypoint term, for recordings that have keypoints.

Silhouettes say where the body is but not which way a limb turns inside its outline, nor which
arm is which when arms cross the trunk; a detector's keypoints say that, with noise and now and
then a wrong limb. :class:`KeypointFitness` adds to the silhouette fitness (Eqs. 6-7, in [0, 1])

    w * mean over cameras c and limb joints j seen in c of min(d_cj / s_c, 1)

where ``d_cj`` is the image distance (pixels) between joint j of the candidate, projected by
camera c's pinhole model, and its detected keypoint, undistorted into the same pinhole image; ``s_c``
is :data:`SCALE_SHARE` of the subject's height in that image; ``w`` is ``tracker.keypoint_weight``.
The cap at 1 keeps a wrong detection from pulling harder than a missing one. Only the 12 limb
joints count (``mmocap.keypoints.LIMB_JOINTS``): detectors place them near the joint centres, not
so the pelvis, thorax and head of the HumanEva skeleton.

It is the evaluator for the search: ``evaluate`` adds the term; everything else (``set_static``,
``counts``, masks) is the silhouette evaluator's.
"""

from __future__ import annotations

import cv2
import numpy as np

#: The distance scale of the keypoint term: this share of the subject's height in the image.
SCALE_SHARE = 0.1


class KeypointFitness:
    """A fitness evaluator plus a keypoint term (the module docstring).

    Parameters
    ----------
    evaluator : FitnessEvaluator
        The silhouette fitness, on the pinhole cameras.
    body : BodyModel
    cameras : sequence of Camera
        The working cameras with their distortion (the keypoints' image).
    model : str
        The keypoints' layout (a key of ``mmocap.keypoints.MODELS``).
    weight : float
    """

    def __init__(self, evaluator, body, cameras, model: str, weight: float):
        from mmocap.keypoints import LIMB_JOINTS, MODELS

        self.base, self.body, self.cameras, self.weight = evaluator, body, list(cameras), float(weight)
        self.joints = np.array([body.marker_names.index(name) for name in LIMB_JOINTS])
        self.keys = np.array([MODELS[model].index(k) for k in LIMB_JOINTS.values()])
        self.projections = np.stack([cam.K @ np.hstack([cam.R, cam.t[:, None]]) for cam in self.cameras])
        self.targets = np.full((len(self.cameras), len(self.keys), 2), np.nan)
        self.scales = np.ones(len(self.cameras))

    def __getattr__(self, name: str):
        return getattr(self.base, name)

    def set_keypoints(self, observed: np.ndarray) -> None:
        """The frame's detections of the subject, ``(C, K, 3)`` (u, v, confidence; NaN where unseen)."""
        for c, cam in enumerate(self.cameras):
            points = observed[c, self.keys, :2]
            seen = np.isfinite(points[:, 0])
            self.targets[c] = np.nan
            if seen.sum() >= 3:
                undistorted = cv2.undistortPoints(points[seen].reshape(-1, 1, 2), cam.K, cam.dist, P=cam.K)
                self.targets[c, seen] = undistorted.reshape(-1, 2)
                spread = np.ptp(self.targets[c, seen, 1])
                self.scales[c] = max(SCALE_SHARE * spread, 1.0)

    def keypoint_cost(self, poses: np.ndarray) -> np.ndarray:
        """``(P,)`` the keypoint term before its weight, 0 where no camera sees a joint."""
        markers = self.body.markers(poses)[:, self.joints]  # (P, 12, 3)
        homogeneous = np.concatenate([markers, np.ones(markers.shape[:2] + (1,))], axis=2)
        total, count = np.zeros(len(poses)), 0
        for c in range(len(self.cameras)):
            seen = np.isfinite(self.targets[c, :, 0])
            if not seen.any():
                continue
            image = homogeneous[:, seen] @ self.projections[c].T  # (P, J, 3)
            with np.errstate(divide="ignore", invalid="ignore"):
                uv = image[..., :2] / image[..., 2:]
            distance = np.linalg.norm(uv - self.targets[c, seen], axis=2) / self.scales[c]
            distance = np.where(np.isfinite(distance) & (image[..., 2] > 0), np.minimum(distance, 1.0), 1.0)
            total += distance.sum(axis=1)
            count += int(seen.sum())
        return total / count if count else total

    def evaluate(self, poses) -> np.ndarray:
        """``(P, 51) float64 -> (P,)``: the silhouette fitness plus the weighted keypoint term."""
        poses = np.asarray(poses, dtype=np.float64)
        fitness = self.base.evaluate(poses)
        if self.weight == 0:
            return fitness
        return fitness + self.weight * self.keypoint_cost(poses.reshape(-1, poses.shape[-1]))
