"""The mask cache: the masks the tracker computes, stored once, read back, never used half-made."""

from __future__ import annotations

import errno
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mmocap import mask_cache
from mmocap.config import load_track_config
from mmocap.datasets import humaneva, synthetic
from mmocap.errors import MmocapError
from mmocap.inputs import open_masks
from mmocap.kernels.base import pack_bits
from mmocap.silhouette import camera_extractor


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    """S1 Gestures trial 2, 10 frames (5 usable), a colour and a grey camera at 160 x 120."""
    root = tmp_path_factory.mktemp("masks")
    synthetic.generate_sequence(root, "S1", "Gestures", 2, n_frames=10, seed=5, cameras=["C2", "BW4"], image_scale=0.25)
    return root


@pytest.fixture
def small_chunks(monkeypatch):
    """Chunks of 2 frames, so that 5 frames make several files per camera."""
    monkeypatch.setattr(mask_cache, "CHUNK", 2)


def _config(root, cache, *extra):
    return load_track_config(None, ["sequence.source=humaneva", f"sequence.root={root}", "sequence.subject=S1",
                                    "sequence.action=Gestures", "sequence.trial=2", "background.background_frames=20",
                                    f"output.mask_cache_folder={cache}", *extra])


def _sequence(root):
    return humaneva.open_sequence(root, "S1", "Gestures", 2)


def _computed(sequence, config) -> dict[int, np.ndarray]:
    """Every usable frame's masks straight from the extractors, as the tracker made them before the cache."""
    extractors = [camera_extractor(sequence, c, config.background) for c in range(len(sequence.cameras))]
    return {n: np.stack([e(image) for e, image in zip(extractors, images)]) for n, images in sequence.iter_images()}


def _read_all(masks) -> dict[int, np.ndarray]:
    sequence = masks.sequence
    return dict(masks.iter_masks(int(sequence.frames[0]), int(sequence.frames[-1])))


def _assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for frame in a:
        np.testing.assert_array_equal(a[frame], b[frame], err_msg=f"frame {frame}")


def _chunk_files(cache: Path) -> list[Path]:
    return sorted(cache.rglob("*.masks"))


def test_cached_masks_are_the_tracker_masks_and_later_users_only_read(root, tmp_path, small_chunks, monkeypatch):
    sequence, config = _sequence(root), _config(root, tmp_path / "cache")
    truth = _computed(sequence, config)
    assert any(m.any() for m in truth.values())  # the person is there
    first = open_masks(config, sequence)
    assert first.fill(sequence.frames)
    # 5 usable frames (video indices 5-9) in chunks of 2: 3 files per camera.
    assert len(_chunk_files(tmp_path / "cache")) == 6
    _assert_same(_read_all(first), truth)

    # A second user neither decodes videos nor fits a background model.
    def refuse(*args, **kwargs):
        raise AssertionError("computed masks that are in the cache")

    monkeypatch.setattr(mask_cache.SequenceMasks, "_compute_chunks", refuse)
    monkeypatch.setattr(mask_cache.SequenceMasks, "extractor", refuse)
    second = open_masks(config, _sequence(root))
    assert second.fill(sequence.frames)
    _assert_same(_read_all(second), truth)


def test_chunks_hold_rows_in_the_cpu_kernels_bit_layout(root, tmp_path):
    sequence, config = _sequence(root), _config(root, tmp_path / "cache")
    masks = open_masks(config, sequence)
    masks.fill(sequence.frames)
    frame = int(sequence.frames[2])
    expected = pack_bits(_computed(sequence, config)[frame].astype(np.uint8)).view(np.uint8)
    for c in range(len(sequence.cameras)):
        index = sequence.video_index(c, frame)
        rows = masks._read_chunk(c, index // mask_cache.CHUNK * mask_cache.CHUNK)
        np.testing.assert_array_equal(rows[index % mask_cache.CHUNK], expected[c])


@pytest.mark.parametrize("cache", [True, False])
def test_packed_frames_are_the_frames_masks_packed(root, tmp_path, cache):
    sequence = _sequence(root)
    config = _config(root, tmp_path / "cache", f"output.mask_cache={str(cache).lower()}")
    masks = open_masks(config, sequence)
    masks.fill(sequence.frames)
    assert masks.cached == cache
    truth = _computed(sequence, config)
    packed = dict(masks.iter_packed(int(sequence.frames[0]), int(sequence.frames[-1])))
    assert packed.keys() == truth.keys()
    for frame, rows in packed.items():
        assert rows.dtype == np.uint8 and rows.shape == (2, 120, 24)  # 160 px: three 64-bit words a row
        np.testing.assert_array_equal(rows, pack_bits(truth[frame].astype(np.uint8)).view(np.uint8))


def test_a_killed_fill_is_completed_and_a_spoilt_file_recomputed(root, tmp_path, small_chunks, monkeypatch):
    sequence, config = _sequence(root), _config(root, tmp_path / "cache")
    truth = _computed(sequence, config)
    open_masks(config, sequence).fill(sequence.frames)
    files = _chunk_files(tmp_path / "cache")
    killed, corrupt, foreign = files[0], files[1], files[4]
    killed.unlink()
    (killed.parent / f".{killed.stem}.abc.tmp.masks").write_bytes(b"half a chunk")  # a kill mid-write
    data = bytearray(corrupt.read_bytes())
    data[-3] ^= 0xFF
    corrupt.write_bytes(bytes(data))
    foreign.write_bytes(files[2].read_bytes())  # a whole, valid chunk of another camera
    masks = open_masks(config, sequence)
    assert len(masks.missing(sequence.frames)) == 3
    computed = []
    original = mask_cache.SequenceMasks._compute_chunks

    def counting(self, camera, firsts):
        for first, rows in original(self, camera, firsts):
            computed.append((camera, first))
            yield first, rows

    monkeypatch.setattr(mask_cache.SequenceMasks, "_compute_chunks", counting)
    assert masks.fill(sequence.frames)
    assert len(computed) == 3  # only what was missing or spoilt
    assert masks.missing(sequence.frames) == []
    _assert_same(_read_all(masks), truth)


def test_the_key_follows_the_settings_and_the_videos(root, tmp_path):
    sequence = _sequence(root)
    plain = mask_cache.camera_key(sequence, 0, _config(root, tmp_path).background)
    assert plain == mask_cache.camera_key(sequence, 0, _config(root, tmp_path).background)
    assert plain != mask_cache.camera_key(sequence, 0, _config(root, tmp_path, "background.erode=1").background)
    assert plain != mask_cache.camera_key(sequence, 0, _config(root, tmp_path).background, undistort=False)
    overrides = _config(root, tmp_path, "background.per_camera={C2: {cd: 9.0}}").background
    assert plain != mask_cache.camera_key(sequence, 0, overrides)
    assert mask_cache.camera_key(sequence, 1, _config(root, tmp_path).background) == mask_cache.camera_key(
        sequence, 1, overrides)  # another camera's overrides do not matter
    # The fill's noise keys no masks of a camera with a plate (it fills nothing), so those caches made
    # before the key stay valid whatever its value.
    for value in ("4.0", "2.5", "measured", "auto"):
        assert plain == mask_cache.camera_key(sequence, 0, _config(root, tmp_path, f"background.hidden_noise={value}").background)


def test_the_core_prior_keys_only_a_keypoint_free_plate_free_recordings_masks(tiny_recording):
    from mmocap.config import BackgroundConfig
    from mmocap.datasets.recording import open_recording

    on, off = BackgroundConfig(), BackgroundConfig(core_prior=False)
    silhouettes = open_recording(tiny_recording, keypoints=False)
    assert mask_cache.camera_key(silhouettes, 0, on) != mask_cache.camera_key(silhouettes, 0, off)
    # With keypoints the prior is their skeletons: the caches made before the key stay valid.
    keypoints = open_recording(tiny_recording, keypoints=True)
    assert mask_cache.camera_key(keypoints, 0, on) == mask_cache.camera_key(keypoints, 0, off)


def test_an_unwritable_cache_folder_leaves_the_masks_right_with_one_note(root, tmp_path):
    sequence, blocker = _sequence(root), tmp_path / "file"
    blocker.write_text("not a folder")
    notes = []
    masks = open_masks(_config(root, blocker / "cache"), sequence, note=notes.append)
    assert not masks.cached
    assert len(notes) == 1 and str(blocker / "cache") in notes[0] and "without a cache" in notes[0]
    _assert_same(_read_all(masks), _computed(sequence, _config(root, tmp_path)))


def test_a_full_disk_leaves_nothing_half_written(root, tmp_path, monkeypatch):
    sequence, config, cache = _sequence(root), _config(root, tmp_path / "cache"), tmp_path / "cache"
    real_write = Path.write_bytes

    def full(self, data):
        real_write(self, data[: len(data) // 2])
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Path, "write_bytes", full)
    notes = []
    masks = open_masks(config, sequence, note=notes.append)
    assert not masks.fill(sequence.frames)
    monkeypatch.undo()
    assert len(notes) == 1 and "disk is full" in notes[0] and str(cache / sequence.name) in notes[0]
    assert [p for p in cache.rglob("*") if p.is_file()] == []
    _assert_same(_read_all(masks), _computed(sequence, config))


def test_bad_threshold_overrides_are_refused_before_any_work(root, tmp_path):
    with pytest.raises(MmocapError, match=r"background\.per_camera\.BW4\.cd: unknown threshold 'cd'"):
        open_masks(_config(root, tmp_path, "background.per_camera={BW4: {cd: 3.0}}"), _sequence(root))


def test_track_with_and_without_the_cache_writes_the_same_poses(root, tmp_path):
    from mmocap.track import run_track

    track = ["body.vertices=1000", "tracker.search=flat", "tracker.evaluations=40", "tracker.population=8"]
    cached = run_track(_config(root, tmp_path / "cache", *track, f"output.folder={tmp_path / 'a'}"), progress=False)
    assert _chunk_files(tmp_path / "cache")
    plain = run_track(_config(root, tmp_path / "cache", *track, "output.mask_cache=false",
                              f"output.folder={tmp_path / 'b'}"), progress=False)
    pd.testing.assert_frame_equal(pd.read_csv(cached.folder / "poses.csv").drop(columns=["eval_ms", "frame_ms"]),
                                  pd.read_csv(plain.folder / "poses.csv").drop(columns=["eval_ms", "frame_ms"]))


def test_mmocap_masks_writes_what_the_tracker_sees_with_the_config(root, tmp_path):
    from typer.testing import CliRunner

    from mmocap.cli import app

    out = tmp_path / "out"
    args = ["masks", str(root), "S1", "Gestures", "2", "--out", str(out), "--frames", "7", "--cameras", "BW4",
            "--set", "background.erode=2", "--set", "background.background_frames=20"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    import cv2

    written = cv2.imread(str(out / "Gestures_2_(BW4)_00007.png"), cv2.IMREAD_GRAYSCALE) > 0
    sequence = humaneva.open_sequence(root, "S1", "Gestures", 2, cameras=["BW4"])
    settings = _config(root, tmp_path, "background.erode=2").background
    expected = camera_extractor(sequence, 0, settings)(dict(sequence.iter_images(7, 7))[7][0])
    np.testing.assert_array_equal(written, expected)
    default = camera_extractor(sequence, 0, _config(root, tmp_path).background)(dict(sequence.iter_images(7, 7))[7][0])
    assert written.sum() < default.sum()  # the erosion the tracker would apply is there
