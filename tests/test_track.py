"""End to end: the tracker on a tiny synthetic sequence (3 cameras at 320x240, 5 usable frames)."""

import json

import numpy as np
import pandas as pd
import pytest

from mmocap.config import load_track_config
from mmocap.datasets.synthetic import generate_sequence
from mmocap.errors import MmocapError
from mmocap.skeleton import PARAM_NAMES
from mmocap.track import run_track


@pytest.fixture(scope="module")
def sequence_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("humaneva")
    generate_sequence(root, "S1", "Walking", n_frames=10, seed=0, cameras=["C1", "C2", "C3"], image_scale=0.5)
    return root


def _config(root, out, *extra):
    overrides = [
        "sequence.source=humaneva", f"sequence.root={root}", "sequence.subject=S1", "sequence.action=Walking",
        "body.vertices=2000", "tracker.evaluations=140", "tracker.population=14", "background.background_frames=20",
        f"output.folder={out}",
    ]  # fmt: skip
    return load_track_config(None, overrides + list(extra))


def _poses(folder):
    return pd.read_csv(folder / "poses.csv")[["frame", "fitness", *PARAM_NAMES]]


@pytest.mark.slow
def test_track_writes_poses_errors_and_run_json(sequence_root, tmp_path):
    summary = run_track(_config(sequence_root, tmp_path / "run"), progress=False)
    folder = tmp_path / "run"
    poses = pd.read_csv(folder / "poses.csv")
    errors = pd.read_csv(folder / "errors.csv")
    assert list(poses["frame"]) == [6, 7, 8, 9, 10]
    assert list(poses.columns[:5]) == ["frame", "fitness", "evaluations", "eval_ms", "frame_ms"]
    assert (poses["evaluations"] == 140).all()
    assert poses["fitness"].between(0, 1).all()
    assert list(errors.columns[:3]) == ["frame", "error_mm", "pelvis_mm"] and len(errors.columns) == 17
    # Started from the first frame's ground truth, a 2000-vertex body with 140 evaluations a
    # frame stays on the person: far closer than a body left standing where it started.
    assert summary.mean_error_mm < 80
    assert summary.mean_error_mm == pytest.approx(errors["error_mm"].mean())
    record = json.loads((folder / "run.json").read_text())
    assert record["status"] == "complete"
    assert record["config"]["tracker"]["evaluations"] == 140
    assert record["summary"]["frames"] == 5
    assert (folder / "error_per_frame.png").exists()


@pytest.mark.slow
def test_interrupted_run_resumes_to_the_same_poses(sequence_root, tmp_path):
    reference = tmp_path / "whole"
    run_track(_config(sequence_root, reference), progress=False)

    def stop_after_two(done, error, seconds):
        if done == 2:
            raise KeyboardInterrupt

    resumed = tmp_path / "resumed"
    with pytest.raises(KeyboardInterrupt):
        run_track(_config(sequence_root, resumed), progress=False, on_frame=stop_after_two)
    assert len(pd.read_csv(resumed / "poses.csv")) == 2
    # A half-written row (a kill in mid-write) is dropped on resume.
    with open(resumed / "poses.csv", "a") as partial:
        partial.write("8,0.5,14")
    summary = run_track(_config(sequence_root, resumed), progress=False)
    assert summary.resumed_from == 2
    pd.testing.assert_frame_equal(_poses(resumed), _poses(reference))
    pd.testing.assert_frame_equal(pd.read_csv(resumed / "errors.csv"), pd.read_csv(reference / "errors.csv"))


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["naive", "simd", "threads"])
def test_strategies_track_identically(sequence_root, tmp_path, strategy):
    last = ["sequence.last_frame=8"]
    run_track(_config(sequence_root, tmp_path / "ts", *last), progress=False)
    run_track(_config(sequence_root, tmp_path / strategy, f"tracker.strategy={strategy}", *last), progress=False)
    pd.testing.assert_frame_equal(_poses(tmp_path / strategy), _poses(tmp_path / "ts"))


def test_frame_range_outside_the_sequence_is_rejected(sequence_root, tmp_path):
    with pytest.raises(MmocapError, match="outside the sequence"):
        run_track(_config(sequence_root, tmp_path / "r", "sequence.last_frame=500"), progress=False)
    assert not (tmp_path / "r").exists()


def test_a_budget_below_the_population_writes_nothing(sequence_root, tmp_path):
    with pytest.raises(MmocapError, match="tracker.evaluations"):
        run_track(_config(sequence_root, tmp_path / "r", "tracker.evaluations=5"), progress=False)
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_a_folder_holding_another_config_is_not_touched(sequence_root, tmp_path):
    folder = tmp_path / "run"
    run_track(_config(sequence_root, folder, "sequence.last_frame=6"), progress=False)
    before = (folder / "poses.csv").read_bytes()
    with pytest.raises(MmocapError, match="different config"):
        run_track(_config(sequence_root, folder, "sequence.last_frame=6", "tracker.seed=5"), progress=False)
    assert (folder / "poses.csv").read_bytes() == before


def test_unwritable_output_folder_is_named(sequence_root, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(MmocapError, match="output.folder"):
        run_track(_config(sequence_root, blocker / "run"), progress=False)


def test_missing_sequence_is_named(tmp_path):
    with pytest.raises(MmocapError, match="S1"):
        run_track(_config(tmp_path / "nowhere", tmp_path / "run"), progress=False)
