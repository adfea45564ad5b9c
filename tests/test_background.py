"""Horprasert background subtraction on small seeded scenes: foreground, shadows, lighting, grey cameras."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from mmocap import background as bg
from mmocap import silhouette as sil
from mmocap.camera import humaneva_like_rig
from mmocap.errors import MmocapError

H, W = 60, 80
SQUARE = (slice(20, 44), slice(30, 58))  # rows, cols of the foreground object
SHADOW = (slice(5, 25), slice(5, 35))


def textured_background(seed: int, grey: bool = False) -> np.ndarray:
    """A smooth muted colour field plus fine texture, float64 (H, W, 3) or (H, W), values ~40-210."""
    rng = np.random.default_rng(seed)
    coarse = cv2.resize(rng.uniform(60, 190, size=(6, 8, 3)), (W, H), interpolation=cv2.INTER_CUBIC)
    grey_level = coarse.mean(axis=2, keepdims=True)
    image = 0.6 * grey_level + 0.4 * coarse + rng.normal(0, 12, size=(H, W, 1))  # colourful but not saturated
    image = np.clip(image, 40, 210)
    return image.mean(axis=2) if grey else image


def shoot(scene: np.ndarray, rng, noise: float = 3.0) -> np.ndarray:
    return np.clip(np.rint(scene + rng.normal(0, noise, size=scene.shape)), 0, 255).astype(np.uint8)


def background_frames(scene, n=40, seed=1):
    rng = np.random.default_rng(seed)
    return np.stack([shoot(scene, rng) for _ in range(n)])


def square_mask():
    mask = np.zeros((H, W), bool)
    mask[SQUARE] = True
    return mask


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


@pytest.fixture(scope="module")
def scene():
    return textured_background(0)


@pytest.fixture(scope="module")
def model(scene):
    return bg.HorprasertModel.fit(background_frames(scene))


@pytest.fixture(scope="module")
def grey_scene():
    return textured_background(2, grey=True)


@pytest.fixture(scope="module")
def grey_model(grey_scene):
    return bg.HorprasertModel.fit(background_frames(grey_scene))


def test_fit_statistics(scene, model):
    assert model.shape == (H, W) and model.channels == 3 and model.is_color
    for arr in (model.mean, model.std, model.a, model.b, model.c):
        assert arr.dtype == np.float32
    np.testing.assert_allclose(model.mean, scene, atol=2.5)  # 5 sigma of a 40-frame mean
    assert np.median(model.std) == pytest.approx(3.0, rel=0.15)
    t = model.thresholds
    assert set(t) == set(bg.COLOR_THRESHOLDS)
    assert 1.0 < t["cd"] < 6.0 and 1.0 < t["diff"] < 6.0 and t["alpha_lo"] < 0 < t["alpha_hi"]
    assert (t["min_brightness"], t["max_brightness"]) == (0.4, 1.5)


def test_detection_rate_bounds_false_positives(scene, model):
    rng = np.random.default_rng(99)
    false = np.mean([model.classify(shoot(scene, rng)).mean() for _ in range(10)])
    assert false < 0.01
    strict = bg.HorprasertModel.fit(background_frames(scene), detection_rate=0.99)
    assert strict.thresholds["cd"] < model.thresholds["cd"]


def test_coloured_square_is_found(scene, model):
    rng = np.random.default_rng(5)
    image = scene.copy()
    image[SQUARE] = [40, 170, 60]
    raw = model.classify(shoot(image, rng))
    assert raw.dtype == np.bool_ and raw.shape == (H, W)
    mask = sil.MaskExtractor(model, min_area=10).extract(shoot(image, rng))
    assert iou(mask, square_mask()) >= 0.95


def test_dark_object_and_dark_background(scene, model):
    """A black object is foreground (too dark for a shadow); so is a white one on a black wall."""
    rng = np.random.default_rng(6)
    image = scene.copy()
    image[SQUARE] = 0.15 * image[SQUARE]
    assert iou(sil.clean_mask(model.classify(shoot(image, rng)), 3, 10), square_mask()) >= 0.95
    dark = scene.copy()
    dark[:, :40] = 8.0
    dark_model = bg.HorprasertModel.fit(background_frames(dark))
    assert not dark_model.bright[:, :38].any() and dark_model.bright[:, 42:].all()
    image = dark.copy()
    on_dark = np.zeros((H, W), bool)
    on_dark[20:44, 6:34] = True
    image[on_dark] = 60.0  # grey: the near-black wall's chromaticity, a "highlight" to alpha
    mask = sil.clean_mask(dark_model.classify(shoot(image, rng)), 3, 10)
    assert iou(mask, on_dark) >= 0.95


def test_bright_object_of_the_same_hue_needs_max_brightness(scene):
    """An object of the wall's hue, 1.8x brighter, is a paper "highlight"; max_brightness keeps it."""
    rng = np.random.default_rng(13)
    dim = 0.6 * scene  # leaves room to brighten without clipping (which would change the hue)
    model = bg.HorprasertModel.fit(background_frames(dim))
    image = dim.copy()
    image[SQUARE] = 1.8 * image[SQUARE]
    frame = shoot(image, rng)
    assert iou(sil.clean_mask(model.classify(frame), 3, 10), square_mask()) >= 0.95
    paper = model.with_thresholds(max_brightness=float("inf"))
    assert paper.classify(frame)[SQUARE].mean() < 0.05
    assert (paper.label(frame)[SQUARE] == bg.HIGHLIGHT).mean() > 0.95


def test_cast_shadow_is_background(scene, model):
    rng = np.random.default_rng(7)
    image = scene.copy()
    image[SHADOW] *= 0.6
    frame = shoot(image, rng)
    assert model.classify(frame)[SHADOW].mean() < 0.02
    labels = model.label(frame)
    assert (labels[SHADOW] == bg.SHADOW).mean() > 0.95
    assert (labels == bg.FOREGROUND).tolist() == model.classify(frame).tolist()
    # Darker than min_brightness is no longer a shadow.
    image[SHADOW] *= 0.5
    assert model.classify(shoot(image, rng))[SHADOW].mean() > 0.98


@pytest.mark.parametrize("gain", [0.9, 1.1])
def test_global_brightness_change_is_not_foreground(scene, model, grey_scene, grey_model, gain):
    rng = np.random.default_rng(8)
    assert model.classify(shoot(scene * gain, rng)).mean() < 0.01
    assert grey_model.classify(shoot(grey_scene * gain, rng)).mean() < 0.01
    labels = model.label(shoot(scene * gain, rng))
    assert (labels == (bg.HIGHLIGHT if gain > 1 else bg.SHADOW)).mean() > 0.9


def test_grey_camera(grey_scene, grey_model):
    assert grey_model.channels == 1 and not grey_model.is_color
    assert set(grey_model.thresholds) == {"diff"}
    rng = np.random.default_rng(9)
    image = grey_scene.copy()
    image[SQUARE] = np.where(image[SQUARE] > 125, image[SQUARE] - 70, image[SQUARE] + 70)
    frame = shoot(image, rng)
    mask = sil.MaskExtractor(grey_model, min_area=10).extract(frame)
    assert iou(mask, square_mask()) >= 0.95
    np.testing.assert_array_equal(grey_model.classify(frame[..., None]), grey_model.classify(frame))
    labels = grey_model.label(frame)
    assert set(np.unique(labels)) <= {bg.BACKGROUND, bg.FOREGROUND}
    assert (labels == bg.FOREGROUND).tolist() == grey_model.classify(frame).tolist()


def test_threshold_overrides(scene, model):
    rng = np.random.default_rng(10)
    image = scene.copy()
    image[SQUARE] = 0.7 * image[SQUARE] + 0.3 * np.array([40, 170, 60])  # a faint object
    frame = shoot(image, rng)
    loose = model.with_thresholds(cd=1.0)
    tight = model.with_thresholds(cd=1e6)
    assert loose.thresholds["cd"] == 1.0 and model.thresholds["cd"] != 1.0
    n_default, n_loose, n_tight = (m.classify(frame).sum() for m in (model, loose, tight))
    assert n_loose > n_default > n_tight
    fitted = bg.HorprasertModel.fit(background_frames(scene), thresholds={"cd": 1.0, "min_brightness": 0.2})
    assert fitted.thresholds["cd"] == 1.0 and fitted.thresholds["min_brightness"] == 0.2
    np.testing.assert_array_equal(fitted.with_thresholds(min_brightness=0.4).classify(frame), loose.classify(frame))
    with pytest.raises(MmocapError, match="unknown threshold"):
        model.with_thresholds(sigma=2.0)
    with pytest.raises(MmocapError, match="valid: diff"):
        bg.HorprasertModel.fit(background_frames(textured_background(2, grey=True)), thresholds={"cd": 2.0})
    with pytest.raises(MmocapError, match="must be a number"):
        model.with_thresholds(cd=float("nan"))


def test_save_load_round_trip(tmp_path, scene, model):
    path = tmp_path / "models" / "C1.bg.npz"
    tuned = model.with_thresholds(cd=3.3)
    tuned.save(path)
    back = bg.HorprasertModel.load(path)
    assert back.thresholds == tuned.thresholds and back.detection_rate == tuned.detection_rate
    for name in ("mean", "std", "a", "b", "c", "bright"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tuned, name))
    image = scene.copy()
    image[SQUARE] = [40, 170, 60]
    frame = shoot(image, np.random.default_rng(11))
    np.testing.assert_array_equal(back.classify(frame), tuned.classify(frame))
    assert [p.name for p in path.parent.iterdir()] == ["C1.bg.npz"]
    other = tmp_path / "model.cache"  # any suffix: the file is written as named
    model.save(other)
    assert bg.HorprasertModel.load(other).thresholds == model.thresholds


def test_load_errors_name_the_file(tmp_path, model):
    with pytest.raises(MmocapError, match="missing.npz"):
        bg.HorprasertModel.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file at all")
    with pytest.raises(MmocapError, match="junk.npz: not a background model file"):
        bg.HorprasertModel.load(junk)
    partial = tmp_path / "partial.npz"
    np.savez(partial, mean=model.mean)
    with pytest.raises(MmocapError, match="partial.npz: not a background model file: missing"):
        bg.HorprasertModel.load(partial)


def test_bad_inputs(scene, model, grey_model):
    frames = background_frames(scene, n=3)
    with pytest.raises(MmocapError, match="frames: frames must be uint8"):
        bg.HorprasertModel.fit(frames.astype(np.float32))
    with pytest.raises(MmocapError, match="frames: must have shape"):
        bg.HorprasertModel.fit(frames[..., :2])
    with pytest.raises(MmocapError, match="at least 2"):
        bg.HorprasertModel.fit(frames[:1])
    with pytest.raises(MmocapError, match="detection_rate"):
        bg.HorprasertModel.fit(frames, detection_rate=1.5)
    with pytest.raises(MmocapError, match=r"frame: expected a \(60, 80, 3\) uint8 frame"):
        model.classify(frames[0, :50])
    with pytest.raises(MmocapError, match="frame: expected"):
        model.classify(frames[0].astype(np.float32))
    with pytest.raises(MmocapError, match="frame: expected"):
        model.classify(frames[0, ..., 0])
    with pytest.raises(MmocapError, match=r"frame: expected a \(60, 80\) uint8 frame"):
        grey_model.classify(frames[0])
    with pytest.raises(MmocapError, match="undistort"):
        sil.MaskExtractor(model, undistort=(np.zeros((H, W), np.float32), np.zeros((H, W + 1), np.float32)))
    with pytest.raises(MmocapError, match="undistort: camera C1 is 640x480"):
        sil.MaskExtractor(model, undistort=humaneva_like_rig()[0])
    with pytest.raises(MmocapError, match="mask"):
        sil.clean_mask(np.zeros((2, 3, 4), bool))


def test_clean_mask():
    mask = np.zeros((H, W), bool)
    mask[10:30, 10:30] = True
    mask[15:25, 15:25] = False  # a hole
    mask[50, 70] = True  # a speck
    mask[40:44, 60:64] = True  # a small blob (16 px)
    cleaned = sil.clean_mask(mask, kernel_size=3, min_area=20)
    assert not cleaned[50, 70] and not cleaned[40:44, 60:64].any() and not cleaned[20, 20]
    assert cleaned[11:29, 10:12].all()  # the opening only rounds the corners
    filled = sil.clean_mask(mask, kernel_size=1, min_area=0, fill_holes=True)
    assert filled[10:30, 10:30].all() and filled[50, 70]
    edge = np.zeros((H, W), bool)
    edge[:20, :20] = True
    edge[:10, :10] = False  # a notch open to the border is not a hole
    assert not sil.clean_mask(edge, 1, 0, fill_holes=True)[:10, :10].any()
    np.testing.assert_array_equal(sil.clean_mask(mask.astype(np.uint8) * 255, 1, 0), mask)


def test_mask_extractor_undistorts(scene, model):
    camera = dataclasses.replace(
        humaneva_like_rig()[0], K=np.array([[80.0, 0, 39.5], [0, 80.0, 29.5], [0, 0, 1]]), width=W, height=H,
        dist=np.array([-0.6, 0.2, 0.0, 0.0, 0.0]),
    )
    image = scene.copy()
    image[SQUARE] = [40, 170, 60]
    frame = shoot(image, np.random.default_rng(12))
    expected = camera.undistort_mask(sil.clean_mask(model.classify(frame), 3, 10))
    by_camera = sil.MaskExtractor(model, min_area=10, undistort=camera).extract(frame)
    by_maps = sil.MaskExtractor(model, min_area=10, undistort=camera.undistort_maps()).extract(frame)
    np.testing.assert_array_equal(by_camera, expected)
    np.testing.assert_array_equal(by_maps, expected)
    assert by_camera.dtype == np.bool_ and not np.array_equal(by_camera, sil.clean_mask(model.classify(frame), 3, 10))


def test_mask_extractor_fit_shortcut(scene):
    camera = dataclasses.replace(
        humaneva_like_rig()[0], K=np.array([[80.0, 0, 39.5], [0, 80.0, 29.5], [0, 0, 1]]), width=W, height=H
    )
    frames = background_frames(scene)
    extractor = sil.MaskExtractor.fit(frames, camera=camera, detection_rate=0.995, min_area=10, cd=4.0)
    assert extractor.model.thresholds["cd"] == 4.0 and extractor.model.detection_rate == 0.995
    image = scene.copy()
    image[SQUARE] = [40, 170, 60]
    frame = shoot(image, np.random.default_rng(14))
    np.testing.assert_array_equal(extractor(frame), extractor.extract(frame))
    assert iou(extractor(frame), camera.undistort_mask(square_mask())) >= 0.95
    with pytest.raises(MmocapError, match="unknown threshold"):
        sil.MaskExtractor.fit(frames, chromaticity=9.0)


def test_grey_cast_shadow_on_texture_is_removed_but_a_dark_object_stays():
    from mmocap.silhouette import textured_shadows

    rng = np.random.default_rng(3)
    floor = (110 + 40 * (rng.random((60, 80)) > 0.5)).astype(np.float32)  # a textured floor
    floor = cv2.GaussianBlur(floor, (3, 3), 0)
    frame = floor.copy()
    frame[10:30, 10:40] *= 0.65  # a soft cast shadow keeps the pattern
    frame[35:55, 45:70] = 40.0  # a dark, flat object hides it
    frame = np.clip(frame + rng.normal(0, 2, frame.shape), 0, 255).astype(np.uint8)
    candidates = np.zeros((60, 80), bool)
    candidates[10:30, 10:40] = True
    candidates[35:55, 45:70] = True
    shadows = textured_shadows(frame, floor, candidates)
    assert shadows[14:26, 14:36].mean() > 0.85  # away from the edge, where windows straddle it
    assert shadows[35:55, 45:70].mean() < 0.05
    assert not shadows[~candidates].any()


def test_erode_peels_the_border():
    from mmocap.silhouette import clean_mask

    mask = np.zeros((20, 20), bool)
    mask[5:15, 5:15] = True
    eroded = clean_mask(mask, kernel_size=1, erode=1)
    assert eroded.sum() == 64 and eroded[6:14, 6:14].all()


def _hidden_person_frames(wall: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Noisy grey frames of ``wall (H, W)`` with a person who never leaves its middle, and their prior."""
    rng = np.random.default_rng(seed)
    frames = np.clip(np.round(wall + rng.normal(scale=2.0, size=(12,) + wall.shape)), 0, 255).astype(np.uint8)
    exclude = np.zeros(frames.shape, bool)
    exclude[:, 20:40, 30:50] = True
    frames[exclude] = 30
    return frames, exclude


def test_a_measured_hidden_noise_trusts_the_fill_of_a_plain_wall_more_than_of_a_cluttered_one_and_auto_no_less():
    plain, cluttered = np.full((60, 80), 140.0), np.full((60, 80), 140.0)
    cluttered[:, 38:44] = 20.0  # a dark post behind the person
    cluttered[10:50:4] = 230.0  # and shelves
    hidden = np.zeros((60, 80), bool)
    hidden[20:40, 30:50] = True
    spreads = {}
    for name, wall in (("plain", plain), ("cluttered", cluttered)):
        frames, exclude = _hidden_person_frames(wall)
        for noise in ("measured", "auto", 4.0):
            model = bg.HorprasertModel.fit(frames, 0.999, exclude=exclude, hidden_noise=noise)
            spreads[name, noise] = float(np.median(model.std[hidden]))
            assert float(np.median(model.std[~hidden])) < 3.0  # the uncovered pixels keep their own noise
    # Either side of the fixed multiple's 4 x the noise; auto takes the measured one below it only.
    assert spreads["plain", "measured"] < 4.0 * 2.0 < spreads["cluttered", "measured"]
    assert spreads["plain", "auto"] == spreads["plain", "measured"]
    assert spreads["cluttered", "auto"] == spreads["cluttered", 4.0]
    mean = np.full((10, 10, 1), 100.0)
    assert bg.fill_error(mean, np.full((10, 10, 1), 4.0), np.ones((10, 10), bool)) == (2.0, 0.0)  # nothing hidden
