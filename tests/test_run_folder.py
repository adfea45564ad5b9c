"""The run folder's files: resume from every torn state a kill can leave, run.json without NaN,
one writer per folder (a lock that a dead process does not keep)."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from mmocap import run_folder
from mmocap.config import TrackConfig
from mmocap.errors import MmocapError
from mmocap.locks import folder_lock
from mmocap.run_folder import POSE_COLUMNS, prepare_run_folder

MARKERS = ("pelvis", "head")
ERROR_HEADER = "frame,error_mm,pelvis_mm,head_mm"


def _config(folder, seed=0):
    return TrackConfig.model_validate({"output": {"folder": str(folder)}, "tracker": {"seed": seed}})


def _pose_line(frame):
    return ",".join([str(frame), "0.25", "300", "4.0", "9.0"] + [f"{0.001 * frame + 0.01 * i!r}" for i in range(51)])


def _error_line(frame):
    return f"{frame},30.5,20.0,41.0"


def _folder(tmp_path, poses: str, errors: str, record=True):
    """A run folder with these CSV bodies (after their headers), as a killed run leaves it."""
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "poses.csv").write_text(",".join(POSE_COLUMNS) + "\n" + poses)
    (folder / "errors.csv").write_text(ERROR_HEADER + "\n" + errors)
    if record:
        config = _config(folder)
        (folder / "run.json").write_text(json.dumps({"status": "running", "config_digest": run_folder.config_digest(config)}))
    return folder


def _lines(n, make):
    return "".join(make(frame) + "\n" for frame in range(6, 6 + n))


@pytest.mark.parametrize(
    ("poses", "errors", "kept"),
    [
        (_lines(3, _pose_line), _lines(3, _error_line), 3),  # a clean stop
        (_lines(3, _pose_line), _lines(2, _error_line), 2),  # killed between the two writes of a frame
        (_lines(2, _pose_line) + _pose_line(8)[:40], _lines(2, _error_line), 2),  # in the middle of the poses row
        (_lines(3, _pose_line), _lines(2, _error_line) + "8,30.", 2),  # in the middle of the errors row
        (_lines(3, _pose_line), _lines(2, _error_line) + _error_line(8), 2),  # a whole errors row but no newline
        (_lines(2, _pose_line) + _pose_line(8)[:-3], _lines(2, _error_line) + "8", 2),  # both cut
        ("", "", 0),  # killed before the first frame
    ],
)
def test_resume_keeps_the_frames_complete_in_both_files(tmp_path, poses, errors, kept):
    folder = _folder(tmp_path, poses, errors)
    files, pose_rows, error_rows, _ = prepare_run_folder(folder, _config(folder), MARKERS, "S1_Walking_1", overwrite=False)
    assert [row[0] for row in pose_rows] == [row[0] for row in error_rows] == [str(f) for f in range(6, 6 + kept)]
    # The files now end after the kept rows, so that the next frame appends a whole line.
    assert (folder / "poses.csv").read_text() == ",".join(POSE_COLUMNS) + "\n" + _lines(kept, _pose_line)
    assert (folder / "errors.csv").read_text() == ERROR_HEADER + "\n" + _lines(kept, _error_line)
    assert json.loads((folder / "run.json").read_text())["status"] == "running"


@pytest.mark.parametrize(
    ("poses", "errors", "record", "message"),
    [
        (_lines(1, _pose_line) + "7,0.5\n" + _lines(1, _pose_line), "", True, r"poses\.csv: line 3 has 2 fields"),
        (_lines(2, _pose_line), "6,30.5,20.0,41.0\n9,30.5,20.0,41.0\n", True, r"errors\.csv: line 3 is frame 9"),
        (_lines(2, _pose_line), _lines(2, _error_line), False, r"run: holds tracked rows but no run\.json"),
    ],
)
def test_damaged_run_folders_are_refused_untouched(tmp_path, poses, errors, record, message):
    folder = _folder(tmp_path, poses, errors, record)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.raises(MmocapError, match=message):
        prepare_run_folder(folder, _config(folder), MARKERS, "S1_Walking_1", overwrite=False)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before


def test_another_configs_run_is_refused_and_overwrite_starts_again(tmp_path):
    folder = _folder(tmp_path, _lines(2, _pose_line), _lines(2, _error_line))
    other = _config(folder, seed=4)
    with pytest.raises(MmocapError, match=r"run\.json: holds a run of a different config"):
        prepare_run_folder(folder, other, MARKERS, "S1_Walking_1", overwrite=False)
    _, pose_rows, _, _ = prepare_run_folder(folder, other, MARKERS, "S1_Walking_1", overwrite=True)
    assert pose_rows == [] and (folder / "poses.csv").read_text() == ",".join(POSE_COLUMNS) + "\n"
    assert json.loads((folder / "run.json").read_text())["config_digest"] == run_folder.config_digest(other)


def test_json_records_never_hold_nan(tmp_path):
    path = tmp_path / "run.json"
    run_folder.write_json(path, {"summary": {"masks_ms_per_frame": float("nan"), "fps": float("inf"), "frames": 3}})
    assert json.loads(path.read_text(), parse_constant=lambda name: pytest.fail(name)) == {
        "summary": {"masks_ms_per_frame": None, "fps": None, "frames": 3}
    }
    path.write_text('{"summary": {"fps": NaN}}')
    with pytest.raises(MmocapError, match=r"run\.json: unreadable \(NaN is not JSON\)"):
        run_folder.read_json(path)
    path.write_text("[1, 2]")
    with pytest.raises(MmocapError, match=r"run\.json: is not a JSON object"):
        run_folder.read_json(path)


def test_a_complete_line_with_a_bad_field_count_is_named(tmp_path):
    folder = _folder(tmp_path, _lines(1, _pose_line) + "7,0.5\n", "")
    with pytest.raises(MmocapError, match=r"poses\.csv: line 3 has 2 fields, the header 56"):
        run_folder.read_poses(folder)


# -- one writer per folder -----------------------------------------------------------------------------

HOLDER = (
    "import sys, time\nfrom pathlib import Path\nfrom mmocap.locks import folder_lock\n"
    "with folder_lock(Path(sys.argv[1]), 'output.folder'):\n    print('held', flush=True)\n    time.sleep(60)\n"
)


@contextlib.contextmanager
def _holder(folder):
    """A process holding ``folder``'s lock until it is killed (SIGKILL) when the block ends."""
    with subprocess.Popen([sys.executable, "-c", HOLDER, str(folder)], stdout=subprocess.PIPE, text=True) as process:
        try:
            assert process.stdout.readline().strip() == "held"
            yield process
        finally:
            process.kill()


def test_a_held_folder_is_refused_and_a_killed_holders_lock_taken_over(tmp_path):
    folder = tmp_path / "run"
    with _holder(folder) as holder:
        with pytest.raises(MmocapError, match=rf"^{folder}: is being written by process {holder.pid} "):
            with folder_lock(folder, "output.folder"):
                pass
    # SIGKILL left the lock file naming a dead process: the next writer takes it over.
    assert (folder / ".lock").read_text().split()[0] == str(holder.pid)
    with folder_lock(folder, "output.folder"):
        assert (folder / ".lock").read_text().split()[0] == str(os.getpid())
    assert not (folder / ".lock").exists()


def test_a_stale_lock_file_of_a_dead_process_is_taken_over(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / ".lock").write_text(f"{dead.stdout.strip()} somehost\n")
    with folder_lock(folder, "output.folder"):
        assert (folder / ".lock").read_text().split()[0] == str(os.getpid())


def test_a_second_sweep_on_a_held_folder_is_one_line_and_exit_2(tmp_path):
    import yaml

    out = tmp_path / "out"
    sweep_file = tmp_path / "sweep.yaml"
    sweep_file.write_text(yaml.safe_dump({"grid": {"tracker.seed": [0]}, "output": str(out)}))
    with _holder(out) as holder:
        started = time.monotonic()
        result = subprocess.run([sys.executable, "-m", "mmocap", "sweep", str(sweep_file), "-q"], capture_output=True,
                                text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip() == f"error: {out}: is being written by process {holder.pid} (one track or sweep per folder); " \
        "wait for it to end or stop it"
    assert time.monotonic() - started < 60 and sorted(p.name for p in out.iterdir()) == [".lock"]


def test_export_does_not_import_the_tracker():
    # the readers and open_run live in run_folder, so export -> track -> plots -> export is gone
    code = "import sys, mmocap.export, mmocap.plots; print([m for m in ('mmocap.track', 'mmocap.sweep') if m in sys.modules])"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "[]"



# -- a run folder is checked, not trusted ------------------------------------------------------------


@pytest.mark.parametrize("damage, kept, reason", [
    (lambda rows: rows[:2] + rows[3:], 2, "row 3 is frame '9', where frame 8 should be"),  # a middle row removed
    (lambda rows: rows[:1] + [[rows[1][0], "x"] + rows[1][2:]] + rows[2:], 1, "frame 7's row holds a value that is not a number"),
    (lambda rows: rows + [["99"] + rows[0][1:]], 4, "holds a row after the last frame to track (9)"),
])
def test_a_damaged_run_keeps_its_intact_frames_and_says_which(tmp_path, damage, kept, reason):
    folder = _folder(tmp_path, _lines(4, _pose_line), _lines(4, _error_line))
    poses = [line.split(",") for line in (folder / "poses.csv").read_text().splitlines()[1:]]
    errors = [line.split(",") for line in (folder / "errors.csv").read_text().splitlines()[1:]]
    damaged = damage(poses)
    (folder / "poses.csv").write_text(",".join(POSE_COLUMNS) + "\n" + "".join(",".join(r) + "\n" for r in damaged))
    if len(damaged) > len(errors):
        errors = errors + [["99"] + errors[0][1:]]
    (folder / "errors.csv").write_text(ERROR_HEADER + "\n" + "".join(",".join(r) + "\n" for r in errors))
    notes = []
    _, pose_rows, _, _ = prepare_run_folder(folder, _config(folder), MARKERS, "S1_Walking_1", overwrite=False,
                                            expected=[6, 7, 8, 9], note=notes.append)
    assert [row[0] for row in pose_rows] == [str(f) for f in range(6, 6 + kept)]
    assert len(notes) == 1 and reason in notes[0] and f"keeping the {kept} frame(s) before it" in notes[0]


def test_a_run_of_other_inputs_is_refused_and_left_as_it_is(tmp_path):
    folder = _folder(tmp_path, _lines(3, _pose_line), _lines(3, _error_line))
    record = json.loads((folder / "run.json").read_text())
    (folder / "run.json").write_text(json.dumps({**record, "inputs_digest": "0123456789abcdef"}))
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.raises(MmocapError, match="holds a run of other inputs: the sequence .* changed since it was tracked"):
        prepare_run_folder(folder, _config(folder), MARKERS, "S1_Walking_1", overwrite=False, inputs_digest="fedcba9876543210")
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before


def test_a_hand_edited_run_json_is_refused(tmp_path):
    from mmocap.run_folder import read_run_config

    folder = _folder(tmp_path, _lines(3, _pose_line), _lines(3, _error_line))
    config = _config(folder)
    record = run_folder.run_record(config, "complete", "S1_Walking_1", None)
    (folder / "run.json").write_text(json.dumps(record, default=str))
    assert read_run_config(folder).body.vertices == config.body.vertices
    record["config"]["body"]["vertices"] = config.body.vertices + 1000
    (folder / "run.json").write_text(json.dumps(record, default=str))
    with pytest.raises(MmocapError, match="its config no longer matches the digest it was tracked with"):
        read_run_config(folder)


def _mark_complete(folder, frames: int, mean_error_mm: float) -> dict:
    """Write the folder's run.json as a finished run's with this summary; its record before."""
    record = json.loads((folder / "run.json").read_text())
    (folder / "run.json").write_text(json.dumps({**record, "status": "complete",
                                                 "summary": {"frames": frames, "mean_error_mm": mean_error_mm}}))
    return record


def test_complete_means_the_files_agree(tmp_path):
    from mmocap.run_folder import finished_summary

    folder = _folder(tmp_path, _lines(3, _pose_line), _lines(3, _error_line))
    config = _config(folder)
    record = _mark_complete(folder, 3, 30.5)
    assert finished_summary(config, [6, 7, 8])["frames"] == 3
    assert finished_summary(config, [6, 7, 8, 9]) is None  # a frame missing
    (folder / "run.json").write_text(json.dumps({**record, "status": "complete", "summary": {"frames": 3, "mean_error_mm": 9.9}}))
    assert finished_summary(config, [6, 7, 8]) is None  # run.json's error is not errors.csv's
    (folder / "poses.csv").unlink()
    assert finished_summary(config, [6, 7, 8]) is None


# -- the skin markers' columns, and runs from before them ---------------------------------------------

SKIN = ("STRN", "C7")
SKIN_HEADER = ERROR_HEADER + ",marker_error_mm,STRN_skin_mm,C7_skin_mm"


def test_the_skin_columns_follow_whether_the_sequence_has_skin_markers(tmp_path):
    assert ",".join(run_folder.error_columns(MARKERS)) == ERROR_HEADER
    assert ",".join(run_folder.error_columns(MARKERS, SKIN)) == SKIN_HEADER
    for skin, header in (((), ERROR_HEADER), (SKIN, SKIN_HEADER)):
        folder = tmp_path / f"run{len(skin)}"
        files, *_ = prepare_run_folder(folder, _config(folder), MARKERS, "S1_Walking_1", overwrite=False, skin_names=skin)
        assert ",".join(files.error_columns) == header
        assert (folder / "errors.csv").read_text() == header + "\n"


def test_an_errors_row_leaves_unknown_skin_markers_and_frames_without_ground_truth_empty():
    assert run_folder.error_row(6, 2, 30.5, [20.0, 41.0]) == ["6", "30.5", "20.0", "41.0"]
    assert run_folder.error_row(6, 2, 30.5, [20.0, 41.0], 2, 12.0, [12.0, float("nan")]) == [
        "6", "30.5", "20.0", "41.0", "12.0", "12.0", ""]
    assert run_folder.error_row(6, 2, None, None, 2, float("nan"), [float("nan")] * 2) == ["6"] + [""] * 6
    assert run_folder.error_row(6, 2, None, None, 2, 5.0, [4.0, 6.0]) == ["6", "", "", "", "5.0", "4.0", "6.0"]


def test_read_errors_keeps_the_joints_apart_from_the_skin_markers(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "errors.csv").write_text(SKIN_HEADER + "\n6,30.5,20.0,41.0,12.0,12.0,\n7,,,,,,\n")
    errors = run_folder.read_errors(folder)
    assert errors.joint_names == MARKERS and errors.per_joint_mm.shape == (2, 2) and errors.skin_names == SKIN
    assert errors.marker_error_mm[0] == 12.0 and np.isnan(errors.marker_error_mm[1])
    np.testing.assert_array_equal(errors.per_skin_mm, [[12.0, np.nan], [np.nan, np.nan]])
    (folder / "errors.csv").write_text(ERROR_HEADER + "\n" + _lines(2, _error_line))
    old = run_folder.read_errors(folder)
    assert old.joint_names == MARKERS and old.marker_error_mm is None and old.per_skin_mm.shape == (2, 0)


def test_a_run_from_before_the_skin_columns_is_complete_and_resumes_in_its_header(tmp_path):
    from mmocap.run_folder import finished_summary

    folder = _folder(tmp_path, _lines(3, _pose_line), _lines(3, _error_line))
    config = _config(folder)
    record = _mark_complete(folder, 3, 30.5)
    assert finished_summary(config, [6, 7, 8])["frames"] == 3  # no marker_error_mm, no mean_marker_error_mm: complete
    # Unfinished: it goes on in its own header, its rows kept, however many skin markers the sequence has.
    (folder / "run.json").write_text(json.dumps({**record, "status": "running"}))
    files, pose_rows, error_rows, _ = prepare_run_folder(folder, config, MARKERS, "S1_Walking_1", overwrite=False,
                                                         expected=[6, 7, 8, 9], skin_names=SKIN)
    assert ",".join(files.error_columns) == ERROR_HEADER and len(pose_rows) == len(error_rows) == 3
    assert (folder / "errors.csv").read_text() == ERROR_HEADER + "\n" + _lines(3, _error_line)
    # Nothing kept (killed before its first frame): it starts in the new header.
    (tmp_path / "empty").mkdir()
    empty = _folder(tmp_path / "empty", "", "")
    files, *_ = prepare_run_folder(empty, _config(empty), MARKERS, "S1_Walking_1", overwrite=False, skin_names=SKIN)
    assert ",".join(files.error_columns) == SKIN_HEADER and (empty / "errors.csv").read_text() == SKIN_HEADER + "\n"


def test_complete_means_the_skin_markers_mean_is_errors_csvs_too(tmp_path):
    from mmocap.run_folder import finished_summary

    folder = _folder(tmp_path, _lines(3, _pose_line), "")
    (folder / "errors.csv").write_text(SKIN_HEADER + "\n" + "".join(_error_line(f) + f",{f}.0,{f}.0,\n" for f in (6, 7, 8)))
    config = _config(folder)
    record = json.loads((folder / "run.json").read_text())
    for stored, complete in ((7.0, True), (9.9, False), (None, False)):
        summary = {"frames": 3, "mean_error_mm": 30.5, "mean_marker_error_mm": stored}
        (folder / "run.json").write_text(json.dumps({**record, "status": "complete", "summary": summary}))
        assert (finished_summary(config, [6, 7, 8]) is not None) == complete


# A recording's run made before a key existed, and run.json had none for it: what its absence meant
# then; the key's values that a sequence with a plate cannot tell apart.
RECORDS_BEFORE = {
    "background.refine_passes": (["sequence.keypoints=false"], 0, "auto", ("0", "auto")),  # refined only on request
    "background.hidden_noise": ([], 4.0, "auto", ("4.0", "auto", "measured", "2.5")),  # the fill's fixed tolerance
    "background.floor_transfer": ([], False, True, ("false", "true")),  # the hidden floor filled in too
    "background.core_prior": (["sequence.keypoints=false"], False, True, ("false", "true")),  # the whole cylinder left out
    "body.arm_lengths": (["sequence.keypoints=false"], "height", "silhouettes", ("height", "silhouettes")),  # the template's arms
    "tracker.previous_pass": (["sequence.keypoints=false"], False, True, ("false", "true")),  # the search alone
}


@pytest.mark.parametrize("key", list(RECORDS_BEFORE))
def test_a_record_from_before_a_key_reads_back_at_what_its_absence_meant(tmp_path, key):
    from mmocap.config import config_to_dict, load_track_config

    extra, then, default, plated_values = RECORDS_BEFORE[key]
    section, name = key.split(".")
    recording = ["sequence.source=recording", "sequence.root=rec", *extra]
    old = load_track_config(None, [*recording, f"{key}={then}"])
    data = config_to_dict(old)
    del data[section][name]
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "run.json").write_text(json.dumps({"config": data, "config_digest": run_folder.config_digest(old)}))
    assert getattr(getattr(run_folder.read_run_config(folder), section), name) == then  # not today's default
    # Today's default is another run of a recording; of a sequence with a plate it changes nothing.
    today = load_track_config(None, recording)
    assert getattr(getattr(today, section), name) == default
    assert run_folder.config_digest(today) != run_folder.config_digest(old)
    plated = [load_track_config(None, [f"{key}={value}"]) for value in plated_values]
    assert len({run_folder.config_digest(config) for config in plated}) == 1


@pytest.mark.parametrize("value", ["4", "-1", "twice", "1.5"])
def test_refine_passes_takes_0_to_3_or_auto(value):
    from mmocap.config import load_track_config
    from mmocap.errors import MmocapError

    with pytest.raises(MmocapError, match=r"background.refine_passes: must be 0, 1, 2, 3 or auto; got "):
        load_track_config(None, [f"background.refine_passes={value}"])


