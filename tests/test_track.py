"""End to end: the tracker on a tiny synthetic sequence (3 cameras at 320x240, 5 usable frames)."""

import json
import shutil

import numpy as np
import pandas as pd
import pytest

from mmocap.body import SKIN_MARKERS, load_body, load_skinned_mesh, skin_marker_vertices
from mmocap.config import load_track_config
from mmocap.datasets.motion import skin_points
from mmocap.datasets.synthetic import generate_sequence
from mmocap.errors import MmocapError
from mmocap.skeleton import PARAM_NAMES
from mmocap.track import SkinMarkers, kept_hypotheses, marker_errors_mm, predicted_start, run_track, skin_markers_of


@pytest.fixture(scope="module")
def sequence_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("humaneva")
    generate_sequence(root, "S1", "Walking", n_frames=10, seed=0, cameras=["C1", "C2", "C3"], image_scale=0.5)
    return root


def _overrides(root, out):
    return [
        "sequence.source=humaneva", f"sequence.root={root}", "sequence.subject=S1", "sequence.action=Walking",
        "body.vertices=2000", "tracker.evaluations=140", "tracker.population=14", "background.background_frames=20",
        f"output.folder={out}",
    ]


def _config(root, out, *extra):
    return load_track_config(None, _overrides(root, out) + list(extra))


def _poses(folder):
    return pd.read_csv(folder / "poses.csv")[["frame", "fitness", *PARAM_NAMES]]


@pytest.fixture(scope="module")
def whole_run(sequence_root, tmp_path_factory):
    """An uninterrupted run of the five frames: (its folder, its summary)."""
    folder = tmp_path_factory.mktemp("whole") / "run"
    return folder, run_track(_config(sequence_root, folder), progress=False)


def _strict_json(path):
    return json.loads(path.read_text(), parse_constant=lambda name: pytest.fail(f"{path.name} holds {name}"))


@pytest.mark.slow
def test_track_writes_poses_errors_and_run_json(whole_run):
    folder, summary = whole_run
    poses = pd.read_csv(folder / "poses.csv")
    errors = pd.read_csv(folder / "errors.csv")
    assert list(poses["frame"]) == [6, 7, 8, 9, 10]
    assert list(poses.columns[:5]) == ["frame", "fitness", "evaluations", "eval_ms", "frame_ms"]
    assert (poses["evaluations"] == 140).all()
    assert poses["fitness"].between(0, 1).all()
    assert list(errors.columns[:3]) == ["frame", "error_mm", "pelvis_mm"] and len(errors.columns) == 26
    # The synthetic ground truth has the skin markers: the paper's marker error follows the joints'.
    assert list(errors.columns[17:]) == ["marker_error_mm"] + [f"{name}_skin_mm" for name in SKIN_MARKERS]
    assert summary.mean_marker_error_mm == pytest.approx(errors["marker_error_mm"].mean())
    # Started from the first frame's ground truth, a 2000-vertex body with 140 evaluations a
    # frame stays on the person: far closer than a body left standing where it started.
    assert summary.mean_error_mm < 80
    assert summary.mean_error_mm == pytest.approx(errors["error_mm"].mean())
    record = _strict_json(folder / "run.json")
    assert record["status"] == "complete"
    assert record["config"]["tracker"]["evaluations"] == 140
    assert record["summary"]["frames"] == 5
    assert (folder / "error_per_frame.png").exists() and not (folder / ".lock").exists()


def test_eq8_with_hand_computed_values():
    truth = np.arange(45, dtype=float).reshape(15, 3) / 10.0
    estimated = truth.copy()
    estimated[4] += [0.006, 0.0, 0.008]  # 6 mm and 8 mm: 10 mm away
    mean, per_joint = marker_errors_mm(estimated, truth)
    np.testing.assert_allclose(per_joint, [0.0] * 4 + [10.0] + [0.0] * 10, atol=1e-9)
    assert mean == pytest.approx(10.0 / 15)
    truth[0] = np.nan  # a joint without ground truth is left out of the mean
    mean, per_joint = marker_errors_mm(estimated, truth)
    assert np.isnan(per_joint[0]) and mean == pytest.approx(10.0 / 14)


# -- the paper's marker error: Eq. 8 on the skin markers ----------------------------------------------

SUBJECT = {"height": 1.78, "thigh": 0.44, "shank": 0.43, "upper_arm": 0.3, "forearm": 0.26}


@pytest.fixture(scope="module")
def skin_case():
    """The tracker's markers for SUBJECT, three seeded poses and the subject's markers at them,
    placed as the synthetic generator places them (the subject's own mesh and vertex rule)."""
    rng = np.random.default_rng(3)
    poses = np.zeros((3, 51))
    poses[:, :3] = [0.2, -0.4, 0.9] + rng.uniform(-0.3, 0.3, (3, 3))
    poses[:, 3:] = rng.uniform(-0.25, 0.25, (3, 48))
    subject_mesh = load_skinned_mesh(SUBJECT)
    truth = skin_points(subject_mesh, poses, skin_marker_vertices(subject_mesh))
    return SkinMarkers(load_body(1000, subject=SUBJECT), SUBJECT), poses, truth


def test_the_marker_error_of_the_true_pose_and_measurements_is_zero(skin_case):
    markers, poses, truth = skin_case
    assert markers.names == tuple(SKIN_MARKERS)
    for pose, measured in zip(poses, truth):
        mean, per_marker = markers.errors_mm(pose, measured)
        assert per_marker.shape == (8,) and mean < 1e-6 and np.all(per_marker < 1e-6)
    # The same pose on a tracker of other measurements is off: its own surface counts.
    other = SkinMarkers(load_body(1000, subject={"height": 1.6}), {"height": 1.6})
    assert other.errors_mm(poses[0], truth[0])[0] > 20


def test_the_marker_error_grows_by_a_known_offset_in_millimetres(skin_case):
    markers, poses, truth = skin_case
    shifted = poses[1].copy()
    shifted[:3] += [0.006, 0.0, -0.008]  # the root 10 mm away: every marker with it
    mean, per_marker = markers.errors_mm(shifted, truth[1])
    np.testing.assert_allclose(per_marker, 10.0, rtol=1e-9)
    assert mean == pytest.approx(10.0)
    # A bent knee moves only the markers below it, by their own distance; the mean is over the 8.
    bent = poses[1].copy()
    bent[PARAM_NAMES.index("LKnee_Rx")] += 0.3
    moved = np.linalg.norm(markers.points(bent[None])[0] - truth[1], axis=1) * 1000.0
    mean, per_marker = markers.errors_mm(bent, truth[1])
    np.testing.assert_allclose(per_marker, moved, rtol=1e-9)
    assert per_marker[list(SKIN_MARKERS).index("LHEE")] > 50 and per_marker[list(SKIN_MARKERS).index("RHEE")] < 1e-6
    assert mean == pytest.approx(moved.sum() / 8)
    # A marker not known in the frame is left out of the mean; none known: no figure.
    measured = truth[1].copy()
    measured[0] = np.nan
    mean, per_marker = markers.errors_mm(shifted, measured)
    assert np.isnan(per_marker[0]) and mean == pytest.approx(10.0)
    assert np.isnan(markers.errors_mm(shifted, np.full((8, 3), np.nan))[0])


def test_the_tracker_surface_shares_the_bodys_skeleton_or_is_refused(skin_case):
    markers, _, _ = skin_case
    body = load_body(1000, subject=SUBJECT)
    np.testing.assert_array_equal(markers.mesh.offsets, body.offsets)
    np.testing.assert_array_equal(markers.mesh.frames, body.frames)
    with pytest.raises(MmocapError, match="another skeleton than the body"):
        SkinMarkers(body, {"height": 1.6})


def test_skin_markers_only_for_a_sequence_that_has_all_of_them(skin_case):
    from types import SimpleNamespace

    body = load_body(1000, subject=SUBJECT)
    every = {name: np.zeros((2, 3)) for name in SKIN_MARKERS}
    assert skin_markers_of(SimpleNamespace(skin_markers=every), body, SUBJECT).names == tuple(SKIN_MARKERS)
    assert skin_markers_of(SimpleNamespace(skin_markers={**every, "LFHD": np.zeros((2, 3))}), body, SUBJECT) is not None
    assert skin_markers_of(SimpleNamespace(skin_markers={k: v for k, v in every.items() if k != "C7"}), body, SUBJECT) is None
    assert skin_markers_of(SimpleNamespace(skin_markers={}), body, SUBJECT) is None
    assert skin_markers_of(SimpleNamespace(), body, SUBJECT) is None  # a recording: no such attribute


@pytest.mark.slow
def test_errors_csv_is_eq8_of_poses_csv_against_the_ground_truth(whole_run):
    from mmocap.inputs import open_run

    folder, _ = whole_run
    inputs = open_run(folder)
    sequence, body = inputs.sequence, inputs.body
    poses = pd.read_csv(folder / "poses.csv")
    errors = pd.read_csv(folder / "errors.csv")
    markers = body.markers(poses[list(PARAM_NAMES)].to_numpy())  # (F, 15, 3) metres
    truth = sequence.joints[np.searchsorted(sequence.frames, poses["frame"].to_numpy())]
    per_joint = np.sqrt(((markers - truth) ** 2).sum(axis=2)) * 1000.0
    np.testing.assert_allclose(errors[[f"{n}_mm" for n in body.marker_names]].to_numpy(), per_joint, rtol=1e-9)
    np.testing.assert_allclose(errors["error_mm"].to_numpy(), per_joint.mean(axis=1), rtol=1e-9)
    # The skin markers: on the tracker's own skinned mesh, posed as tracked, against the subject's.
    mesh = load_skinned_mesh(sequence.subject)
    points = skin_points(mesh, poses[list(PARAM_NAMES)].to_numpy(), skin_marker_vertices(mesh))
    index = np.searchsorted(sequence.frames, poses["frame"].to_numpy())
    measured = np.stack([sequence.skin_markers[name][index] for name in SKIN_MARKERS], axis=1)
    per_marker = np.linalg.norm(points - measured, axis=2) * 1000.0
    np.testing.assert_allclose(errors[[f"{n}_skin_mm" for n in SKIN_MARKERS]].to_numpy(), per_marker, rtol=1e-9)
    np.testing.assert_allclose(errors["marker_error_mm"].to_numpy(), per_marker.mean(axis=1), rtol=1e-9)
    assert json.loads((folder / "run.json").read_text())["summary"]["mean_marker_error_mm"] == pytest.approx(
        per_marker.mean())


@pytest.mark.slow
def test_the_closing_line_gives_the_joint_and_the_skin_marker_error(sequence_root, whole_run):
    from typer.testing import CliRunner

    from mmocap.cli import app

    folder, summary = whole_run
    result = CliRunner().invoke(app, ["track", *[a for item in _overrides(sequence_root, folder) for a in ("--set", item)]])
    assert result.exit_code == 0, result.output
    assert (f"mean error {summary.mean_error_mm:.1f} mm (median {summary.median_error_mm:.1f} mm) at the joint centres, "
            f"{summary.mean_marker_error_mm:.1f} mm at the skin markers") in result.output
    assert "nan" not in result.output


def _joints_only(folder):
    """``folder`` as a run from before the skin columns left it: errors.csv and run.json without them."""
    errors = pd.read_csv(folder / "errors.csv", dtype=str, keep_default_na=False)
    joints = list(errors.columns[:list(errors.columns).index("marker_error_mm")])
    lines = (folder / "errors.csv").read_text().splitlines(keepends=True)
    (folder / "errors.csv").write_text("".join(",".join(line.rstrip("\n").split(",")[:len(joints)]) + "\n" for line in lines))
    record = json.loads((folder / "run.json").read_text())
    del record["summary"]["mean_marker_error_mm"]
    (folder / "run.json").write_text(json.dumps(record))


@pytest.mark.slow
def test_a_run_from_before_the_skin_columns_stays_complete_and_resumes_in_its_header(sequence_root, whole_run, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(whole_run[0], old)
    _joints_only(old)
    before = {p.name: p.read_bytes() for p in old.iterdir()}
    again = run_track(_config(sequence_root, old), progress=False)
    assert {p.name: p.read_bytes() for p in old.iterdir()} == before  # complete as it is: nothing tracked again
    assert again.resumed_from == 5 and np.isnan(again.mean_marker_error_mm)
    # Cut after 3 frames: the 2 left are tracked in the old header, the poses those of the whole run.
    for name in ("poses.csv", "errors.csv", "quality.csv"):
        path = old / name
        path.write_text("".join(path.read_text().splitlines(keepends=True)[:4]))
    record = json.loads((old / "run.json").read_text())
    (old / "run.json").write_text(json.dumps({**record, "status": "running", "summary": None}))
    resumed = run_track(_config(sequence_root, old), progress=False)
    assert resumed.resumed_from == 3 and np.isnan(resumed.mean_marker_error_mm)
    errors = pd.read_csv(old / "errors.csv")
    assert len(errors.columns) == 17 and len(errors) == 5
    pd.testing.assert_frame_equal(_poses(old), _poses(whole_run[0]))
    assert _strict_json(old / "run.json")["summary"]["mean_marker_error_mm"] is None


@pytest.mark.slow
def test_rerunning_a_finished_run_changes_nothing_and_writes_no_nan(sequence_root, whole_run, tmp_path):
    folder, summary = whole_run
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    again = run_track(_config(sequence_root, folder), progress=False)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert (again.frames, again.mean_error_mm, again.resumed_from) == (5, summary.mean_error_mm, 5)
    # Killed after its last frame, before run.json said complete: finished now, with no NaN.
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    record = _strict_json(copy / "run.json")
    (copy / "run.json").write_text(json.dumps(dict(record, status="running", summary=None)))
    finished = run_track(_config(sequence_root, copy), progress=False)
    record = _strict_json(copy / "run.json")
    assert record["status"] == "complete" and record["summary"]["masks_ms_per_frame"] is None
    assert finished.mean_error_mm == summary.mean_error_mm


@pytest.mark.slow
def test_interrupted_run_resumes_to_the_same_poses(sequence_root, whole_run, tmp_path):
    reference = whole_run[0]

    def stop_after_two(done, error, seconds):
        if done == 2:
            raise KeyboardInterrupt

    resumed = tmp_path / "resumed"
    with pytest.raises(KeyboardInterrupt):
        run_track(_config(sequence_root, resumed), progress=False, on_frame=stop_after_two)
    assert len(pd.read_csv(resumed / "poses.csv")) == 2
    # A kill between the two writes of frame 8, in the middle of its errors row.
    with open(resumed / "poses.csv", "a") as poses, open(resumed / "errors.csv", "a") as errors:
        poses.write((reference / "poses.csv").read_text().split("\n")[3] + "\n")
        errors.write("8,0.5")
    summary = run_track(_config(sequence_root, resumed), progress=False)
    assert summary.resumed_from == 2
    pd.testing.assert_frame_equal(_poses(resumed), _poses(reference))
    pd.testing.assert_frame_equal(pd.read_csv(resumed / "errors.csv"), pd.read_csv(reference / "errors.csv"))


@pytest.mark.slow
@pytest.mark.parametrize("optimizer", ["pso", "de", "apf"])
@pytest.mark.parametrize("search", ["hierarchical", "flat"])
def test_other_optimizers_track_inside_the_joint_limits(sequence_root, tmp_path, optimizer, search):
    from mmocap.skeleton import load_joint_limits

    folder = tmp_path / "run"
    summary = run_track(_config(sequence_root, folder, f"tracker.optimizer={optimizer}", f"tracker.search={search}",
                                "sequence.last_frame=8"), progress=False)
    poses = pd.read_csv(folder / "poses.csv")
    values = poses[list(PARAM_NAMES)].to_numpy()
    limits = load_joint_limits()
    assert list(poses["frame"]) == [6, 7, 8] and (poses["evaluations"] == 140).all()
    assert np.isfinite(values).all() and np.all(values >= limits.lower) and np.all(values <= limits.upper)
    assert poses["fitness"].between(0, 1).all() and np.isfinite(pd.read_csv(folder / "errors.csv")["error_mm"]).all()
    assert summary.mean_error_mm < 80  # still on the person, as CMA-ES is (test_track_writes_poses_errors_and_run_json)
    assert _strict_json(folder / "run.json")["config"]["tracker"]["optimizer"] == optimizer


@pytest.mark.slow
@pytest.mark.parametrize(
    ("overrides", "stop"),
    [
        (["tracker.search=hierarchical", "tracker.optimizer=cmaes", "tracker.prediction=0"], 2),  # the former default
        (["tracker.optimizer=cmaes", "sequence.last_frame=9"], 2),
        (["sequence.last_frame=8"], 1),  # one row: nothing to predict from yet
    ],
)
def test_interrupted_runs_of_other_searches_and_optimizers_resume_to_the_same_poses(sequence_root, tmp_path, overrides, stop):
    # The default (flat PSO, predicted starts) stopped after two frames is the test above.
    reference = tmp_path / "whole"
    run_track(_config(sequence_root, reference, *overrides), progress=False)

    def stop_early(done, error, seconds):
        if done == stop:
            raise KeyboardInterrupt

    resumed = tmp_path / "resumed"
    with pytest.raises(KeyboardInterrupt):
        run_track(_config(sequence_root, resumed, *overrides), progress=False, on_frame=stop_early)
    assert len(pd.read_csv(resumed / "poses.csv")) == stop
    assert run_track(_config(sequence_root, resumed, *overrides), progress=False).resumed_from == stop
    pd.testing.assert_frame_equal(_poses(resumed), _poses(reference))
    assert (pd.read_csv(resumed / "poses.csv")["evaluations"] == 140).all()


HIERARCHICAL = ["tracker.search=hierarchical"]
TWELVE_STEP = [*HIERARCHICAL, "tracker.hierarchy=12-step", "tracker.evaluations=200", "tracker.stage_population=null"]


@pytest.mark.slow
@pytest.mark.parametrize(
    "strategy,search",
    [("naive", HIERARCHICAL), ("simd", HIERARCHICAL), ("threads", HIERARCHICAL), ("numpy", TWELVE_STEP), ("simd", [])],
    ids=["naive", "simd", "threads", "numpy-12-step", "simd-flat"],
)
def test_strategies_track_identically(sequence_root, tmp_path, strategy, search):
    # In the hierarchical search threads-simd and simd render sub-trees, naive and threads copy
    # a base image, numpy ORs over one: the same counts, so the same poses; the default flat
    # search renders whole bodies.
    last = ["sequence.last_frame=8", *search]
    run_track(_config(sequence_root, tmp_path / "ts", *last), progress=False)
    run_track(_config(sequence_root, tmp_path / strategy, f"tracker.strategy={strategy}", *last), progress=False)
    pd.testing.assert_frame_equal(_poses(tmp_path / strategy), _poses(tmp_path / "ts"))


@pytest.mark.slow
def test_frame_range_outside_the_sequence_is_rejected(sequence_root, tmp_path):
    with pytest.raises(MmocapError, match="outside the sequence"):
        run_track(_config(sequence_root, tmp_path / "r", "sequence.last_frame=500"), progress=False)
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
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


@pytest.mark.slow
def test_unwritable_output_folder_is_named(sequence_root, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(MmocapError, match="output.folder"):
        run_track(_config(sequence_root, blocker / "run"), progress=False)


def test_missing_sequence_is_named(tmp_path):
    with pytest.raises(MmocapError, match="S1"):
        run_track(_config(tmp_path / "nowhere", tmp_path / "run"), progress=False)


@pytest.mark.slow
def test_per_camera_overrides_name_the_camera_and_key(sequence_root, tmp_path):
    from mmocap.camera import CameraRig, humaneva_like_rig
    from mmocap.silhouette import check_overrides

    with pytest.raises(MmocapError, match=r"^background.per_camera.C9: no camera 'C9'; the cameras are C1, C2, C3$"):
        run_track(_config(sequence_root, tmp_path / "r", "background.per_camera={C9: {cd: 3.0}}"), progress=False)
    assert not (tmp_path / "r").exists()
    config = load_track_config(None, ["background.per_camera={BW1: {cd: 3.0}}"])
    with pytest.raises(MmocapError, match=r"^background.per_camera.BW1.cd: unknown threshold 'cd' for the grey camera BW1"):
        check_overrides(CameraRig(tuple(humaneva_like_rig())), config.background)


@pytest.mark.slow
def test_a_plated_sequence_has_no_background_to_refine(sequence_root, tmp_path):
    with pytest.raises(MmocapError, match=r"^background.refine_passes: every camera of the sequence has an empty-scene plate"):
        run_track(_config(sequence_root, tmp_path / "r", "background.refine_passes=1"), progress=False)
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_refine_passes_auto_refines_a_recording_only_without_keypoints(sequence_root, tiny_recording):
    from mmocap.inputs import open_sequence, refine_passes

    for extra, expected in (("sequence.keypoints=false", 1), ("sequence.keypoints=true", 0)):
        config = _recording_config(tiny_recording, "unused", extra)
        assert config.background.refine_passes == "auto"
        assert refine_passes(config, open_sequence(config)) == expected
    plated = _config(sequence_root, "unused")  # a plate in every camera: nothing to refine, and no error
    assert plated.background.refine_passes == "auto" and refine_passes(plated, open_sequence(plated)) == 0


def test_the_predicted_start_moves_only_the_root_translation_on():
    before, previous = np.zeros(len(PARAM_NAMES)), np.full(len(PARAM_NAMES), 0.1)
    previous[:3] = [1.0, 0.5, 0.9]
    start = predicted_start(previous, np.r_[[0.98, 0.5, 0.9], before[3:]], 0.5)
    np.testing.assert_allclose(start[:3], [1.01, 0.5, 0.9])
    np.testing.assert_array_equal(start[3:], previous[3:])  # the angles start where they were
    assert predicted_start(previous, None, 0.5) is previous  # the first frame has no last move
    assert predicted_start(previous, before, 0.0) is previous


def test_prediction_off_keeps_the_digest_of_runs_from_before_the_key():
    from mmocap.config import config_to_dict, pose_relevant
    from mmocap.run_folder import config_digest

    def config(*overrides):
        return load_track_config(None, ["tracker.search=flat", *overrides])

    # Off, the key is left out of what the digest hashes, as in the runs written before it existed.
    assert "prediction" not in pose_relevant(config_to_dict(config("tracker.prediction=0")))["tracker"]
    assert config_digest(config("tracker.prediction=0")) != config_digest(config("tracker.prediction=0.5"))


@pytest.mark.slow
def test_prediction_moves_the_start_on_but_not_from_the_rest_pose(sequence_root, tmp_path):
    def poses(*overrides):
        folder = tmp_path / "_".join(overrides).replace("=", "-")
        run_track(_config(sequence_root, folder, "sequence.last_frame=8", *overrides), progress=False)
        return _poses(folder)

    # From a start fitted to the first frame, the later frames start moved on.
    off, on = poses("tracker.prediction=0"), poses("tracker.prediction=1")
    pd.testing.assert_frame_equal(off.iloc[:1], on.iloc[:1])
    assert not off.iloc[2].equals(on.iloc[2])
    # The rest pose is no pose of the sequence: the second frame does not move on from it.
    off, on = poses("tracker.init=rest", "tracker.prediction=0"), poses("tracker.init=rest", "tracker.prediction=1")
    pd.testing.assert_frame_equal(off.iloc[:2], on.iloc[:2])


# -- recordings: no plate, no ground-truth start, keypoints or none ----------------------------------


def _recording_config(folder, out, *extra):
    overrides = ["sequence.source=recording", "body.vertices=1000", "tracker.evaluations=80", "tracker.population=8",
                 "background.background_frames=8", f"output.folder={out}", "sequence.last_frame=8", *extra]
    return load_track_config(None, overrides, {"sequence.root": (folder, "test")})


@pytest.mark.slow
def test_a_recording_with_keypoints_is_tracked_and_its_quality_written(tiny_recording, tmp_path):
    notes = []
    summary = run_track(_recording_config(tiny_recording, tmp_path / "run"), progress=False, note=notes.append)
    assert not any(line.startswith("body:") for line in notes)  # its segments are measured from the keypoints
    quality = pd.read_csv(tmp_path / "run" / "quality.csv")
    assert summary.frames == 8 and list(quality["frame"]) == list(range(1, 9))
    assert quality["keypoint_px"].notna().all() and (quality["iou"] > 0.3).all()
    assert summary.ground_truth_frames == 8 and summary.mean_error_mm < 80  # 80 evaluations of a 1000-vertex body
    record = json.loads((tmp_path / "run" / "run.json").read_text())
    assert record["config"]["tracker"]["init"] == "auto" and record["subject"]["from"] == "the sequence"
    assert record["subject"]["measurements"]["height"] == 1.78 and set(record["calibration_check_px"]) == {"C1", "C2", "C3",
                                                                                                           "BW1"}


def test_the_start_keeps_the_best_heading_facing_the_other_way_beside_the_best():
    def facing(*degrees):  # hypotheses sorted best first, each ended at its heading
        return [{"history": [np.r_[np.zeros(5), np.radians(d)]], "fitness": i} for i, d in enumerate(degrees)]

    def headings(kept):
        return [round(float(np.degrees(h["history"][-1][5]))) for h in kept]

    # Front and back look alike: a back-facing hypothesis third in the first frame is still compared.
    assert headings(kept_hypotheses(facing(10, 30, 200, 50), count=2)) == [10, 200]
    assert headings(kept_hypotheses(facing(350, 20, 160), count=2)) == [350, 160]  # across 0 degrees
    assert headings(kept_hypotheses(facing(10, 30, 60), count=2)) == [10, 30]  # none faces away: the next best
    assert headings(kept_hypotheses(facing(10))) == [10]
    # By default four go on: the runner-up of the first frame too, although it faces nearly the
    # best's way (the rest pose fits no first frame well, so which of the two is nearer is not yet known).
    assert headings(kept_hypotheses(facing(270, 225, 45, 90, 135, 0))) == [270, 45, 225, 90]


@pytest.mark.slow
def test_a_recording_without_keypoints_chooses_its_heading_then_resumes_to_the_same_poses(tiny_recording, tmp_path):
    # With its limbs restarted each frame (tracker.limb_restarts).
    config = _recording_config(tiny_recording, tmp_path / "whole", "sequence.keypoints=false", "background.refine_passes=0",
                               "tracker.limb_restarts=4")
    notes = []
    run_track(config, progress=False, note=notes.append)
    # Without keypoints only the height is known: the user is told what that costs and what to do.
    assert any(line.startswith("body: only the subject's height is known") and "body.measurements" in line
               for line in notes)
    whole = _poses(tmp_path / "whole")
    assert list(whole["frame"]) == list(range(1, 9))
    # run.json says how the heading was chosen: 8 hypotheses, 4 of them over 6 frames.
    choice = json.loads((tmp_path / "whole" / "run.json").read_text())["start_choice"]
    assert choice["hypotheses"] == 8 and choice["frames"] == 6 and 0 <= choice["heading_gap_deg"] <= 180
    assert choice["fitness_gap"] >= 0 and choice["chosen"]["mean_fitness"] <= choice["runner_up"]["mean_fitness"]
    assert set(pd.read_csv(tmp_path / "whole" / "poses.csv")["evaluations"]) == {80}  # restarts spent within the budget
    apart = (choice["chosen"]["heading_deg"] - whole["Root_Rz"].iloc[5] * 180 / np.pi) % 360  # either side of 0
    assert min(apart, 360 - apart) < 1e-6
    # Killed after the heading was chosen (6 frames): the resumed run writes what the whole one did.
    shutil.copytree(tmp_path / "whole", tmp_path / "cut")
    for name in ("poses.csv", "errors.csv", "quality.csv"):
        path = tmp_path / "cut" / name
        path.write_text("".join(path.read_text().splitlines(keepends=True)[:8]))  # header + 7 frames
    record = json.loads((tmp_path / "cut" / "run.json").read_text())
    (tmp_path / "cut" / "run.json").write_text(json.dumps({**record, "status": "running", "summary": None}))
    summary = run_track(_recording_config(tiny_recording, tmp_path / "cut", "sequence.keypoints=false",
                                          "background.refine_passes=0", "tracker.limb_restarts=4"), progress=False)
    assert summary.resumed_from == 7
    pd.testing.assert_frame_equal(_poses(tmp_path / "cut"), whole)
    assert json.loads((tmp_path / "cut" / "run.json").read_text())["start_choice"] == choice  # kept by the resume


@pytest.mark.slow
def test_a_recording_without_keypoints_is_tracked_again_on_a_background_refined_from_its_first_pass(tiny_recording, tmp_path):
    notes = []
    config = _recording_config(tiny_recording, tmp_path / "run", "sequence.keypoints=false", "background.refine_passes=1")
    summary = run_track(config, progress=False, note=notes.append)
    first = tmp_path / "run" / "previous-pass"
    refined, plain = (json.loads((folder / "run.json").read_text()) for folder in (tmp_path / "run", first))
    assert refined["background_refinements"] == 1 and plain["background_refinements"] == 0
    assert plain["status"] == "complete" and list(_poses(first)["frame"]) == list(range(1, 9))
    assert any("fitted again with the previous pass's tracked body" in line for line in notes)
    # The refined background finds more of the person: the tracked body agrees better with the masks.
    assert summary.iou_mean > plain["summary"]["iou_mean"]
    # Only the height is known: the arms were measured from the first pass, and the second tracked with them.
    measured = json.loads((first / "arm_lengths.json").read_text())
    assert set(measured["measured"]) == {"upper_arm", "forearm"}
    scales = measured["trials"]["scales"]
    assert scales[0] <= measured["scale"] <= scales[-1] and len(measured["trials"]["mean_fitness"]) == len(scales)
    for name, length in measured["measured"].items():  # both segments scaled alike from the template's
        assert length == pytest.approx(measured["template_m"][name] * measured["scale"], abs=1e-4)
        assert refined["subject"]["measurements"][name] == length and name not in plain["subject"]["measurements"]
    assert any(line.startswith("body: the arms measured from the previous pass's silhouettes: upper arm ")
               for line in notes)
    # Each frame also tried the previous pass's pose, within the budget: no frame ends on a pose that
    # the previous pass's pose of the frame beats on both the refined masks and that pass's own.
    from mmocap.inputs import open_inputs, previous_pass_config
    from mmocap.kernels import make_evaluator

    assert (pd.read_csv(tmp_path / "run" / "poses.csv")["evaluations"] == config.tracker.evaluations).all()
    inputs = open_inputs(config, progress=False)
    own = open_inputs(previous_pass_config(config, 1), progress=False).masks
    evaluator = make_evaluator(config.tracker.strategy, inputs.body, list(inputs.rig))
    before, after = _poses(first).set_index("frame"), _poses(tmp_path / "run").set_index("frame")
    for (frame, masks), (_, previous_masks) in zip(inputs.masks.iter_masks(1, 8), own.iter_masks(1, 8), strict=True):
        poses = np.stack([after.loc[frame, list(PARAM_NAMES)].to_numpy(), before.loc[frame, list(PARAM_NAMES)].to_numpy()])
        evaluator.set_masks(masks)
        on_refined = evaluator.evaluate(poses)
        evaluator.set_masks(previous_masks)
        on_own = evaluator.evaluate(poses)
        assert not (on_refined[1] < on_refined[0] - 1e-12 and on_own[1] < on_own[0] - 1e-12)
    from mmocap.body import skeleton_measurements
    from mmocap.inputs import open_run

    assert skeleton_measurements(open_run(tmp_path / "run").body)["upper_arm"] == pytest.approx(
        measured["measured"]["upper_arm"], abs=1e-6)  # render and export rebuild the body it tracked
    # Also from a copy of the run without the measurement file (results committed without it):
    # the lengths its run.json records build the same body.
    tracked = open_run(tmp_path / "run").body
    (first / "arm_lengths.json").rename(tmp_path / "aside.json")
    np.testing.assert_array_equal(open_run(tmp_path / "run").body.vx, tracked.vx)
    (tmp_path / "aside.json").rename(first / "arm_lengths.json")
    # A second call finds both passes finished and the arms measured, and tracks nothing.
    again = run_track(config, progress=False)
    assert again.resumed_from == summary.frames
    assert json.loads((first / "arm_lengths.json").read_text()) == measured
    # What the run cost, in a sweep's runs.csv: both passes tracked every frame.
    from mmocap.sweep import finished_row

    row = finished_row(config)
    assert row["frame_ms_per_frame"] == pytest.approx(refined["summary"]["frame_ms_per_frame"]
                                                      + plain["summary"]["frame_ms_per_frame"])
    assert row["eval_ms_per_frame"] == pytest.approx(refined["summary"]["fitness_ms_per_frame"]
                                                     + plain["summary"]["fitness_ms_per_frame"])


@pytest.mark.slow
def test_without_ground_truth_the_summary_says_so_instead_of_an_error_figure(tiny_recording, tmp_path):
    from helpers.recordings import editable_copy
    from typer.testing import CliRunner

    from mmocap.cli import app

    folder = editable_copy(tiny_recording, tmp_path / "rec")
    shutil.rmtree(folder / "ground_truth")
    result = CliRunner().invoke(app, ["track", "--recording", str(folder), "--out", str(tmp_path / "run"), "--set",
                                      "sequence.last_frame=3", "--set", "body.vertices=1000", "--evaluations", "40",
                                      "--set", "tracker.population=8", "--set", "background.background_frames=8"])
    assert result.exit_code == 0, result.output
    assert "no ground truth, so no error figure" in result.output and "nan" not in result.output
    assert "silhouette IoU" in result.output and "0 frame(s) lost" in result.output
    assert "most frames are lost" not in result.output
    errors = pd.read_csv(tmp_path / "run" / "errors.csv")
    assert errors["error_mm"].isna().all() and len(errors) == 3


@pytest.mark.slow
def test_a_run_that_loses_most_frames_says_where_to_look(tiny_recording, tmp_path):
    from typer.testing import CliRunner

    from mmocap.cli import app

    # The rest pose at the world origin, metres from the subject, and too few evaluations to get there.
    result = CliRunner().invoke(app, ["track", "--recording", str(tiny_recording), "--out", str(tmp_path / "run"), "--set",
                                      "sequence.last_frame=3", "--set", "body.vertices=1000", "--evaluations", "8",
                                      "--set", "tracker.population=8", "--set", "background.background_frames=8",
                                      "--set", "tracker.init=rest", "--set", "tracker.keypoint_weight=0"])
    assert result.exit_code == 0, result.output
    assert "3 frame(s) lost" in result.output and "most frames are lost" in result.output
    assert "mmocap masks" in result.output
