"""The hidden floor behind a person who stays, taken from the other cameras that see it."""

from __future__ import annotations

import cv2
import numpy as np

from mmocap import plate
from mmocap.background import MIN_UNCOVERED, HorprasertModel
from mmocap.camera import humaneva_like_rig
from mmocap.floor_transfer import Transfer, floor_points, grey, transfer_backgrounds

W, H = 160, 120
TILE = 0.4  # metres


def _floor_colour(points: np.ndarray) -> np.ndarray:
    """``(P, 3)`` BGR of a floor of tiles in four colours at ``points (P, 3)``; NaN off the floor."""
    palette = np.array([[60.0, 90.0, 160.0], [170.0, 150.0, 120.0], [90.0, 170.0, 90.0], [200.0, 200.0, 210.0]])
    on_floor = np.isfinite(points[:, 0])
    x, y = np.where(on_floor, points[:, 0], 0.0), np.where(on_floor, points[:, 1], 0.0)
    colour = palette[(np.floor(x / TILE) + 2 * np.floor(y / TILE)).astype(np.int64) % 4]
    colour[~on_floor] = np.nan
    return colour


def _views(gains=None):
    """The seven cameras, each one's image of the tiled floor (a wall of its own grey above the
    horizon) as its background mean, and the floor mask."""
    cameras = humaneva_like_rig(width=W, height=H)
    gains = gains or {}
    means, floors = [], []
    rows, cols = np.mgrid[0:H, 0:W]
    for c, cam in enumerate(cameras):
        points = floor_points(cam, rows.ravel(), cols.ravel())
        colour = _floor_colour(points)
        on_floor = np.isfinite(colour[:, 0])
        colour[~on_floor] = 100.0 + 15.0 * c  # walls no two cameras see alike
        image = colour.reshape(H, W, 3) * gains.get(c, 1.0)
        means.append(image if cam.is_color else grey(image))
        floors.append(on_floor.reshape(H, W))
    return cameras, means, floors


def _hidden_by_a_person(camera) -> np.ndarray:
    """``(H, W) bool``: where a person standing at the rig's centre hides the background."""
    return plate.cylinder_prior(np.zeros(2), camera, (H, W), radius=0.4, height=1.8)


def test_the_hidden_floor_is_what_the_other_cameras_see_there():
    cameras, means, floors = _views()
    knowns = [np.ones((H, W), bool) for _ in cameras]
    hidden = _hidden_by_a_person(cameras[0])
    knowns[0] = ~hidden
    for c in range(1, len(cameras)):  # the others do not see behind the person either
        knowns[c] = ~_hidden_by_a_person(cameras[c])
    transfers = transfer_backgrounds(cameras, means, knowns, [2.0] * len(cameras))
    moved = transfers[0].valid
    assert not (moved & ~hidden).any()  # only hidden pixels are transferred
    rows, cols = np.mgrid[0:H, 0:W]
    behind = np.linalg.norm(np.nan_to_num(floor_points(cameras[0], rows.ravel(), cols.ravel())[:, :2], nan=1e3), axis=1)
    near = hidden & (behind.reshape(H, W) < 2.5)  # the floor up to 2.5 m behind them, most of it hidden from
    assert moved[near].mean() > 0.3  # the others too; what at least two others see of it is transferred
    assert not moved[~floors[0]].any()  # and never what is not floor
    error = np.abs(transfers[0].values[moved] - means[0][moved]).max(axis=1)
    assert np.mean(error < 10.0) > 0.9  # the tiles behind the person, not a fill of their surroundings
    assert transfers[0].error < 10.0


def test_a_camera_with_another_exposure_is_brought_to_this_ones():
    cameras, means, floors = _views(gains={1: 1.25, 2: 0.8})
    knowns = [~_hidden_by_a_person(cam) for cam in cameras]
    transfer = transfer_backgrounds(cameras, means, knowns, [2.0] * len(cameras))[0]
    assert transfer.valid.sum() > 100
    error = np.abs(transfer.values[transfer.valid] - means[0][transfer.valid]).max(axis=1)
    assert np.mean(error < 10.0) > 0.9


def test_a_grey_camera_takes_grey_levels_and_a_colour_camera_colour_cameras_only():
    cameras, means, _ = _views()
    colour, grey_camera = 0, 3  # C1, BW1
    assert cameras[colour].is_color and not cameras[grey_camera].is_color
    knowns = [~_hidden_by_a_person(cam) for cam in cameras]
    transfers = transfer_backgrounds(cameras, means, knowns, [2.0] * len(cameras))
    assert transfers[colour].values.shape == (H, W, 3) and transfers[grey_camera].values.shape == (H, W, 1)
    assert transfers[grey_camera].valid.any()
    # Without the two other colour cameras, C1 has no sample: grey ones cannot say its colours.
    kept = [0, 3, 4, 5, 6]
    alone = transfer_backgrounds([cameras[c] for c in kept], [means[c] for c in kept], [knowns[c] for c in kept],
                                 [2.0] * len(kept))[0]
    assert not alone.valid.any() and np.isnan(alone.error)


def test_one_other_camera_is_not_enough():
    cameras, means, _ = _views()
    pair = [3, 4]
    knowns = [~_hidden_by_a_person(cameras[c]) for c in pair]
    transfers = transfer_backgrounds([cameras[c] for c in pair], [means[c] for c in pair], knowns, [2.0, 2.0])
    assert not any(t.valid.any() for t in transfers)  # floor_transfer.MIN_VIEWS others must agree


def test_cameras_that_disagree_give_nothing():
    cameras, means, floors = _views()
    knowns = [~_hidden_by_a_person(cam) for cam in cameras]
    rng = np.random.default_rng(0)
    for c in range(1, len(cameras)):  # every other camera sees its own noise, not the floor
        means[c] = rng.uniform(0, 255, means[c].shape)
    transfer = transfer_backgrounds(cameras, means, knowns, [2.0] * len(cameras))[0]
    assert transfer.valid.mean() < 0.01


def test_a_transferred_background_finds_clothes_that_match_the_fill():
    rng = np.random.default_rng(1)
    floor = rng.integers(60, 200, (H, W, 3)).astype(np.float64)  # a floor whose tiles the fill cannot guess
    hidden = np.zeros((H, W), bool)
    hidden[40:90, 60:100] = True
    guess = cv2.inpaint(np.clip(np.round(floor), 0, 255).astype(np.uint8), hidden.astype(np.uint8), 5, cv2.INPAINT_TELEA)
    frames = []
    for _ in range(12):
        frame = floor + rng.normal(scale=2.0, size=floor.shape)
        frame[hidden] = guess[hidden]  # trousers the colour of the filled-in floor, in every frame
        frames.append(np.clip(np.round(frame), 0, 255).astype(np.uint8))
    frames = np.stack(frames)
    exclude = np.repeat(hidden[None], len(frames), axis=0)
    assert ((~exclude).sum(axis=0) < MIN_UNCOVERED)[hidden].all()
    filled = HorprasertModel.fit(frames, 0.999, exclude=exclude).classify(frames[0])
    told = Transfer(np.where(hidden[..., None], floor, 0.0), hidden, error=2.0)
    transferred = HorprasertModel.fit(frames, 0.999, exclude=exclude, transferred=told).classify(frames[0])
    assert filled[hidden].mean() < 0.2  # the fill hides them
    assert transferred[hidden].mean() > filled[hidden].mean() + 0.4  # the floor the others see does not
    assert transferred[~hidden].mean() < 0.01


def test_a_recordings_transfer_moves_only_hidden_pixels(tiny_recording):
    from mmocap.config import BackgroundConfig
    from mmocap.datasets.recording import open_recording

    recording = open_recording(tiny_recording, keypoints=False)
    settings = BackgroundConfig(background_frames=6)
    frames, exclude, certain, transfer = plate.fit_inputs(recording, 0, settings)
    assert transfer is not None and transfer.valid.shape == exclude.shape[1:]
    assert not (transfer.valid & ((~exclude).sum(axis=0) >= MIN_UNCOVERED)).any()
    assert plate.fit_inputs(recording, 0, settings.model_copy(update={"floor_transfer": False}))[3] is None
    # Each camera's inputs are handed out once, then made again if asked for again.
    again = plate.fit_inputs(recording, 0, settings)
    assert np.array_equal(again[1], exclude) and np.array_equal(again[3].valid, transfer.valid)


def test_a_recording_with_an_empty_scene_video_for_one_camera_transfers_the_others_hidden_floor(tiny_recording, tmp_path):
    import shutil

    from helpers.recordings import CAMERAS, editable_copy

    from mmocap.config import BackgroundConfig
    from mmocap.datasets.recording import open_recording

    folder = editable_copy(tiny_recording, tmp_path / "recording")
    video = next((folder / "videos").glob(f"{CAMERAS[1]}.*"))
    (folder / "background").mkdir()
    shutil.copy(video, folder / "background" / video.name)  # a "plate" video for one camera only
    recording = open_recording(folder, keypoints=False)
    assert recording.has_plate(1) and not recording.has_plate(0)
    frames, exclude, certain, transfer = plate.fit_inputs(recording, 0, BackgroundConfig(background_frames=6))
    assert transfer.values.shape[:2] == exclude.shape[1:]
    assert not (transfer.valid & ((~exclude).sum(axis=0) >= MIN_UNCOVERED)).any()
