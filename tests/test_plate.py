"""Backgrounds without a plate: a person who never leaves is found once a prior keeps them out."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers.recordings import CAMERAS

from mmocap import plate
from mmocap.background import HorprasertModel
from mmocap.camera import humaneva_like_rig
from mmocap.config import BackgroundConfig
from mmocap.datasets.recording import open_recording
from mmocap.errors import MmocapError
from mmocap.keypoints import MODELS

H, W = 60, 80


def _scene(n: int = 20, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` noisy frames of a textured wall with a 'person' (a dark block) that never moves, and its mask."""
    rng = np.random.default_rng(seed)
    wall = rng.integers(80, 200, (H, W, 3)).astype(np.float64)
    person = np.zeros((H, W), bool)
    person[15:50, 30:45] = True
    frames = []
    for _ in range(n):
        frame = wall + rng.normal(scale=2.0, size=wall.shape)
        frame[person] = [40.0, 60.0, 150.0]  # the same clothes in every frame
        frames.append(np.clip(np.round(frame), 0, 255).astype(np.uint8))
    return np.stack(frames), person


def test_a_person_who_never_leaves_is_background_to_a_plain_fit_but_not_to_a_masked_one():
    frames, person = _scene()
    plain = HorprasertModel.fit(frames, 0.999)
    assert plain.classify(frames[0])[person].mean() < 0.05  # the trunk that never moves is in the plate
    exclude = np.zeros(frames.shape[:3], bool)
    exclude[:, 12:53, 27:48] = True  # the person's box, grown: what a prior gives
    masked = HorprasertModel.fit(frames, 0.999, exclude=exclude)
    found = masked.classify(frames[0])
    assert found[person].mean() > 0.95  # the inpainted background is the wall around, not the person
    assert found[~exclude[0]].mean() < 0.01  # and the noise model, fitted away from the person, still holds


def test_a_lower_hidden_noise_finds_more_of_a_person_dressed_like_the_wall_around():
    frames, person = _scene()
    wall = np.median(frames[0][~person], axis=0)
    frames[:, person] = np.clip(wall + 12.0, 0, 255).astype(np.uint8)  # clothes a shade off the filled-in wall
    exclude = np.zeros(frames.shape[:3], bool)
    exclude[:, 12:53, 27:48] = True
    found = {noise: HorprasertModel.fit(frames, 0.999, exclude=exclude, hidden_noise=noise).classify(frames[0])
             for noise in (1.5, 4.0)}
    assert found[1.5][person].mean() > found[4.0][person].mean() + 0.15
    assert found[1.5][~exclude[0]].mean() < 0.01  # the pixels that were uncovered keep their own noise model


def test_a_masked_fit_with_nothing_excluded_sees_the_same_foreground_as_a_plain_fit():
    frames, _ = _scene(seed=1)
    probe = frames[3].copy()
    probe[5:15, 5:20] = 250
    plain = HorprasertModel.fit(frames, 0.99).classify(probe)
    masked = HorprasertModel.fit(frames, 0.99, exclude=np.zeros(frames.shape[:3], bool)).classify(probe)
    assert plain[5:15, 5:20].all() and masked[5:15, 5:20].all()
    assert abs(plain.mean() - masked.mean()) < 0.01


def test_the_keypoint_prior_covers_the_bones_and_grows_with_the_person():
    names = MODELS["BODY_25B"]
    person = np.full((1, len(names), 3), np.nan)
    for name, (u, v) in {"LShoulder": (50, 30), "RShoulder": (30, 30), "LHip": (46, 70), "RHip": (34, 70),
                         "LKnee": (47, 95), "LAnkle": (48, 118), "Head": (40, 12)}.items():
        person[0, names.index(name)] = [u, v, 0.9]
    prior = plate.person_prior(person, names, (140, 100))
    assert prior[30, 40] and prior[50, 40] and prior[105, 47] and prior[12, 40]  # torso, shin, head
    assert not prior[60, 5] and not prior[125, 90]
    wider = plate.person_prior(person, names, (140, 100), margin=0.3)
    assert wider.sum() > prior.sum() and (wider | ~prior).all()


def test_the_cylinder_prior_is_where_a_camera_sees_the_standing_person():
    camera = humaneva_like_rig()[0]
    prior = plate.cylinder_prior(np.array([0.3, -0.2]), camera, (480, 640))
    foot, head = camera.project(np.array([[0.3, -0.2, 0.0], [0.3, -0.2, 1.8]]))
    for u, v in (foot, head):
        assert prior[int(round(v)), int(round(u))]
    assert 0.02 < prior.mean() < 0.3


def _box_masks(rig, centre, size=(0.3, 0.3, 1.7), shape=(480, 640)):
    """Each camera's (H, W) bool image of a standing box (a person's stand-in) at ``centre``."""
    import cv2

    axes = [np.linspace(-s / 2, s / 2, 7) for s in size[:2]] + [np.linspace(0.0, size[2], 18)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3) + [centre[0], centre[1], 0.0]
    masks = []
    for cam in rig:
        image = np.zeros(shape, np.uint8)
        cv2.fillConvexPoly(image, cv2.convexHull(np.round(cam.project(points)).astype(np.int32)), 1)
        masks.append(image.astype(bool))
    return masks


def test_the_hull_prior_is_as_tight_as_the_person_and_drops_what_one_camera_alone_sees():
    rig, centre = humaneva_like_rig(), np.array([0.3, -0.2])
    truth = _box_masks(rig, centre)
    masks = [np.stack([m, m]) for m in truth]  # two frames
    masks[0][:, 10:60, 10:60] = True  # a light that only the first camera sees
    priors = plate.hull_exclusions(masks, np.stack([centre, centre]), list(rig))
    for cam, prior, person in zip(rig, priors, truth):
        cylinder = plate.cylinder_prior(centre, cam, person.shape)
        assert prior.shape == (2, *person.shape)
        assert prior[0][person].mean() > 0.95  # the person is left out of the statistics
        assert prior[0].sum() < 0.8 * cylinder.sum()  # far less of the background than by the cylinder
    assert not priors[0][:, 10:60, 10:60].any()  # the light is background there: no other camera sees it


def test_the_core_priors_hull_keeps_only_what_every_camera_that_sees_it_holds():
    rig, centre = humaneva_like_rig(), np.array([0.3, -0.2])
    truth = _box_masks(rig, centre)
    # A dark cabinet filled in as foreground behind the subject, on the rays of all but one camera.
    cabinet = _box_masks(rig, centre + [0.0, 0.4], size=(0.15, 0.15, 1.0))
    masks = [np.stack([person | (cab if c else False)]) for c, (person, cab) in enumerate(zip(truth, cabinet))]
    centres = np.stack([centre])
    lenient = plate.hull_exclusions(masks, centres, list(rig))
    strict = plate.hull_exclusions(masks, centres, list(rig), every_camera=True)
    alone = [cab & ~plate.dilated(person, 6) for person, cab in zip(truth, cabinet)]
    assert all(prior[0][person].mean() > 0.95 for prior, person in zip(strict, truth))  # the person stays out
    seen = [c for c in range(1, len(rig)) if alone[c].sum() > 20]  # where the person does not hide it
    assert len(seen) >= 4
    assert all(lenient[c][0][alone[c]].mean() > 0.5 for c in seen)  # all cameras but a third keep it
    assert all(strict[c][0][alone[c]].mean() < 0.1 for c in seen)  # every camera does not
    # A camera that does not see a point has no say on it: the person cut off in camera 0's image.
    cropped = [np.stack([person]) for person in truth]
    rows = np.flatnonzero(truth[0].any(axis=1))
    top = rows[0] + (rows[-1] - rows[0]) // 2  # camera 0 sees only the person's upper half
    shifted = [dataclasses.replace(rig[0], height=int(top))] + list(rig[1:])
    cropped[0] = cropped[0][:, :top]
    kept = plate.hull_exclusions(cropped, centres, shifted, every_camera=True)
    assert kept[1][0][truth[1]].mean() > 0.95


def test_the_core_prior_holds_a_person_who_stays_and_what_moves_near_them_but_not_the_room_or_a_bystander():
    rig, centre = humaneva_like_rig(), np.array([0.3, -0.2])
    trunk = _box_masks(rig, centre, size=(0.4, 0.3, 1.8))  # still, in both frames: in no motion mask
    arm = _box_masks(rig, centre + [0.45, 0.0], size=(0.1, 0.1, 0.6))  # out sideways, in frame 1 only
    bystander = _box_masks(rig, centre + [-2.0, 0.0])
    moving = [np.stack([b, a | b]) for a, b in zip(arm, bystander)]
    priors = plate.core_exclusions(moving, np.stack([centre, centre]), list(rig))
    for cam, prior, person, reach, other in zip(rig, priors, trunk, arm, bystander):
        cylinder = plate.cylinder_prior(centre, cam, person.shape)
        assert prior.shape == (2, *person.shape)
        assert prior[0][person].all() and prior[1][person].all()  # the trunk, though it never moves
        assert prior[1][reach].all()  # the arm where it moves
        assert prior[0].sum() < 0.6 * cylinder.sum()  # far less of the room than the whole cylinder
        assert not prior[:, other & ~cylinder].any()  # a bystander's motion is theirs, not the subject's


@pytest.mark.slow
def test_a_recordings_hull_prior_covers_the_subject_tighter_than_the_cylinder(tiny_recording):
    from mmocap.datasets.synthetic import read_true_masks

    recording = open_recording(tiny_recording, keypoints=False)
    numbers, _ = plate.sample_frames(recording, 0, 6)
    _, loose, _ = plate.background_frames(recording, 0, BackgroundConfig(background_frames=6, core_prior=False))
    _, exclude, _ = plate.background_frames(recording, 0, BackgroundConfig(background_frames=6, hull_prior=True))
    video_frames, truth = read_true_masks(tiny_recording / "ground_truth" / "silhouettes" / f"{CAMERAS[0]}.npz")
    silhouettes = truth[[list(video_frames).index(n) for n in numbers]]
    assert exclude[silhouettes].mean() > 0.9 and exclude.mean() < loose.mean()


@pytest.mark.slow
def test_a_recordings_core_prior_covers_the_subject_with_less_of_the_room_than_the_cylinder(tiny_recording):
    from mmocap.datasets.synthetic import read_true_masks

    recording = open_recording(tiny_recording, keypoints=False)
    numbers, _ = plate.sample_frames(recording, 0, 6)
    _, cylinder, _ = plate.background_frames(recording, 0, BackgroundConfig(background_frames=6, core_prior=False))
    _, core, _ = plate.background_frames(recording, 0, BackgroundConfig(background_frames=6))
    video_frames, truth = read_true_masks(tiny_recording / "ground_truth" / "silhouettes" / f"{CAMERAS[0]}.npz")
    silhouettes = truth[[list(video_frames).index(n) for n in numbers]]
    assert core[silhouettes].mean() > 0.95 and core.sum() < 0.8 * cylinder.sum()


@pytest.mark.slow
@pytest.mark.parametrize("keypoints", [True, False])
def test_a_recordings_plate_free_prior_covers_the_subject(tiny_recording, keypoints):
    from mmocap.datasets.synthetic import read_true_masks

    recording = open_recording(tiny_recording, keypoints=keypoints)
    numbers, _ = plate.sample_frames(recording, 0, 6)
    frames, exclude, certain = plate.background_frames(recording, 0, BackgroundConfig(background_frames=6))
    assert frames.shape[0] == exclude.shape[0] == 6 and frames.shape[1:3] == (120, 160) and certain is None
    video_frames, truth = read_true_masks(tiny_recording / "ground_truth" / "silhouettes" / f"{CAMERAS[0]}.npz")
    silhouettes = truth[[list(video_frames).index(n) for n in numbers]]
    assert exclude[silhouettes].mean() > 0.95  # the person is left out of the statistics
    assert exclude.mean() < 0.6  # and most of the background is not


@pytest.mark.slow
def test_without_keypoints_the_subjects_region_follows_the_subject_and_leaves_far_foreground_out(tiny_recording):
    from mmocap.datasets.synthetic import read_true_masks

    recording = open_recording(tiny_recording, keypoints=False)
    assert recording.subject_region(0, 3) is None  # nobody placed before the background is estimated
    plate.background_frames(recording, 0, BackgroundConfig(background_frames=6))
    video_frames, truth = read_true_masks(tiny_recording / "ground_truth" / "silhouettes" / f"{CAMERAS[0]}.npz")
    for frame in (1, 6, 12):  # sampled frames and a frame between two of them
        region = recording.subject_region(0, frame)
        silhouette = truth[list(video_frames).index(frame)]
        assert region[silhouette].all() and region.mean() < 0.8
    numbers, centres = recording.__dict__["_subject_floor"]
    subject_place = np.median(recording.joints[:, :, :2], axis=(0, 1))
    assert np.linalg.norm(centres - subject_place, axis=1).max() < 0.5  # the region is where the subject walks
    cam = recording.rig[1]  # C2 sees the place of a bystander 2.5 m beside the subject, as high as a hip
    u, v = np.round(cam.project(np.append(centres[0] + [-2.5, 0.0], 1.0)[None])[0]).astype(int)
    assert 0 <= u < cam.width and 0 <= v < cam.height and not recording.subject_region(1, int(numbers[0]))[v, u]


def _true_tracked_body(recording, frames):
    """A :class:`plate.TrackedBody` whose poses are fitted to the recording's ground-truth joints."""
    from mmocap.body import load_body
    from mmocap.first_pose import fit_pose_to_joints

    body = load_body(1000, subject=recording.subject)
    rows = [int(f) - int(recording.frames[0]) for f in frames]
    poses = np.stack([fit_pose_to_joints(body, recording.joints[r]) for r in rows])
    return plate.TrackedBody(body, recording.cameras, np.asarray(frames), poses)


@pytest.mark.slow
def test_a_tracked_body_prior_is_tighter_than_the_cylinder_and_marks_where_the_person_always_was(tiny_recording):
    from mmocap.datasets.synthetic import read_true_masks

    settings = BackgroundConfig(background_frames=6)
    recording = open_recording(tiny_recording, keypoints=False)
    _, loose, _ = plate.background_frames(recording, 0, settings.model_copy(update={"core_prior": False}))
    recording.tracked_body = _true_tracked_body(recording, recording.frames[:12])
    numbers, _ = plate.sample_frames(recording, 0, 6, among=recording.tracked_body.frames)
    assert numbers.max() <= 12  # the background is sampled where the pass tracked
    _, exclude, certain = plate.background_frames(recording, 0, settings)
    video_frames, truth = read_true_masks(tiny_recording / "ground_truth" / "silhouettes" / f"{CAMERAS[0]}.npz")
    silhouettes = truth[[list(video_frames).index(n) for n in numbers]]
    assert exclude[silhouettes].mean() > 0.9  # the person is still left out
    assert exclude.mean() < 0.5 * loose.mean()  # but far less of the background than by the cylinder
    always = silhouettes.all(axis=0)
    assert certain.any() and certain[always].mean() > 0.5 and silhouettes.any(axis=0)[certain].mean() > 0.9


@pytest.mark.slow
def test_without_keypoints_what_the_first_pass_saw_move_stays_out_of_a_refined_background(tiny_recording):
    from mmocap.datasets.synthetic import read_true_masks

    settings = BackgroundConfig(background_frames=6)
    recording = open_recording(tiny_recording, keypoints=False)
    wrong = _true_tracked_body(recording, recording.frames[:12])
    wrong.poses[:, 1] += 0.8  # a first pass that put the body 0.8 m from the walking subject
    recording.tracked_body = plate.TrackedBody(wrong.body, recording.cameras, wrong.frames, wrong.poses)
    numbers, frames = plate.sample_frames(recording, 0, 6, among=recording.tracked_body.frames)
    _, exclude, _ = plate.background_frames(recording, 0, settings)
    video_frames, truth = read_true_masks(tiny_recording / "ground_truth" / "silhouettes" / f"{CAMERAS[0]}.npz")
    silhouettes = truth[[list(video_frames).index(n) for n in numbers]]
    bodies, _ = plate.dilated_priors([recording.tracked_body.silhouette(0, int(n)) for n in numbers])
    moving = plate.first_pass_moving(recording, 0, frames, settings)
    assert bodies[silhouettes].mean() < 0.02  # the wrong body misses the subject
    assert (exclude >= moving).all() and exclude[silhouettes].mean() > 0.1  # what moved is left out all the same


def test_certain_pixels_are_foreground_and_must_fit_the_model():
    from mmocap.silhouette import MaskExtractor

    frames, person = _scene()
    exclude = np.zeros(frames.shape[:3], bool)
    exclude[:, 12:53, 27:48] = True
    certain = plate.certain_foreground(exclude, radius=3)
    assert certain[person].all() and not certain[~exclude[0]].any()  # the box eroded back to the person
    model = HorprasertModel.fit(frames, 0.999, exclude=exclude)
    plain = MaskExtractor(model, min_area=10).extract(frames[0])
    pinned = MaskExtractor(model, min_area=10, certain=certain).extract(frames[0])
    assert (pinned | ~certain).all() and pinned.sum() >= plain.sum()
    with pytest.raises(MmocapError, match="must have shape"):
        MaskExtractor(model, certain=certain[:-1])
