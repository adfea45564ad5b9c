"""The command line as a user meets it: help, one-line errors, exit codes."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from processes import default_sigint

# Subprocesses import this checkout's mmocap, whatever their working folder.
_ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")])}


def _mmocap(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mmocap", *args], capture_output=True, text=True, cwd=cwd, timeout=120,
                          env=_ENV)


def test_help_lists_the_commands_without_importing_numba_or_cma():
    code = (
        "import sys\n"
        "from typer.testing import CliRunner\n"
        "from mmocap.cli import app\n"
        "result = CliRunner().invoke(app, ['--help'])\n"
        "assert result.exit_code == 0, result.output\n"
        "print(result.output)\n"
        "print('HEAVY', sorted(m for m in ('numba', 'cma', 'cv2', 'dask', 'matplotlib') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120).stdout
    for command in ("track", "sweep", "report", "bench", "synth", "render", "export", "calib", "data"):
        assert command in out
    assert "HEAVY []" in out


def test_bad_config_key_is_one_line_and_exit_2(tmp_path):
    config = tmp_path / "typo.yaml"
    config.write_text("tracker:\n  evaluatons: 100\n")
    result = _mmocap("track", str(config))
    assert result.returncode == 2
    assert result.stderr.strip() == f"error: {config}: tracker.evaluatons: unknown key"
    assert "Traceback" not in result.stderr + result.stdout


def test_negative_evaluations_on_the_command_line(tmp_path):
    result = _mmocap("track", "--evaluations", "-5", "--out", str(tmp_path / "run"))
    assert result.returncode == 2
    assert "tracker.evaluations" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "run").exists()


def test_unknown_strategy_names_the_choices():
    result = _mmocap("track", "--strategy", "gpu-magic")
    assert result.returncode == 2
    assert "unknown strategy 'gpu-magic'" in result.stderr and "threads-simd" in result.stderr


def _mmocap_limited(file_size: int, *args, cwd):
    """``mmocap ARGS`` in a process whose writes fail past ``file_size`` bytes (EFBIG), as on a full disk."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (file_size, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))

    return subprocess.run([sys.executable, "-m", "mmocap", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=120, preexec_fn=limit, env=_ENV)


def _one_error_line(result) -> str:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in result.stderr, result.stderr
    return lines[0]


def _rig_file(tmp_path):
    from mmocap import calib
    from mmocap.camera import humaneva_like_rig

    source = tmp_path / "rig.yml"
    calib.write_cameras(humaneva_like_rig(), source)
    return source


def test_python_dash_m_mmocap_is_the_command_line():
    result = subprocess.run([sys.executable, "-m", "mmocap", "--help"], capture_output=True, text=True, timeout=120, env=_ENV)
    assert result.returncode == 0 and "calib" in result.stdout and "track" in result.stdout


@pytest.mark.parametrize("target, files", [
    ("out.yml", ["out.yml"]), ("out.toml", ["out.toml"]), ("em", ["em/intri.yml", "em/extri.yml"]),
    ("cal", ["cal/C1.cal"]),
])
def test_calib_convert_on_a_full_disk_is_one_line_and_writes_nothing(tmp_path, target, files):
    source = _rig_file(tmp_path)
    to = {"em": ["--to", "easymocap"], "cal": ["--to", "humaneva"]}.get(target, [])
    # 300 bytes: a .cal file (~420 bytes) and every other output are cut short.
    result = _mmocap_limited(300, "calib", "convert", str(source), target, *to, cwd=tmp_path)
    line = _one_error_line(result)
    assert "cannot write: File too large" in line and target in line
    assert "camera(s)" not in result.stdout
    for name in files:
        assert not (tmp_path / name).exists()
    assert not [p for p in tmp_path.rglob(".*")]


def test_calib_convert_keeps_the_sequence_camera_order(tmp_path):
    source = _rig_file(tmp_path)
    assert _mmocap("calib", "convert", str(source), "cal", "--to", "humaneva", cwd=tmp_path).returncode == 0
    result = _mmocap("calib", "convert", "cal", "back.yml", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "7 camera(s) (C1, C2, C3, BW1, BW2, BW3, BW4)" in result.stdout


@pytest.mark.parametrize("args", [
    ["calib", "convert", "rig.yml", "notes.txt/calib/out.yml"],
    ["calib", "convert", "rig.yml", "notes.txt/em", "--to", "easymocap"],
    ["bench", "-s", "numpy", "--json", "notes.txt/bench.json"],
    ["synth", "S1_Walking", "--short", "--root", "notes.txt/data"],
    ["track", "--set", "sequence.root=notes.txt/data", "--out", "run"],
])
def test_a_path_below_a_regular_file_is_one_line(tmp_path, args):
    _rig_file(tmp_path)
    (tmp_path / "notes.txt").write_text("mine\n")
    line = _one_error_line(_mmocap(*args, cwd=tmp_path))
    assert "notes.txt is a file, not a folder" in line
    assert (tmp_path / "notes.txt").read_text() == "mine\n"


def test_synth_force_never_deletes_a_folder_it_did_not_make(tmp_path):
    subject = tmp_path / "data" / "short" / "S1"
    (subject / "Image_Data").mkdir(parents=True)
    (subject / "Image_Data" / "Walking_1_(C1).avi").write_bytes(b"my own video")
    (subject / "notes.txt").write_text("mine\n")
    for extra in ([], ["--force"]):
        line = _one_error_line(_mmocap("synth", "S1_Walking", "--short", "--root", "data", *extra, cwd=tmp_path))
        assert "S1: holds files that mmocap synth did not make" in line
    assert (subject / "notes.txt").read_text() == "mine\n"
    assert (subject / "Image_Data" / "Walking_1_(C1).avi").read_bytes() == b"my own video"
    # With the generator's marker but a file of someone else's, --force still deletes nothing.
    (subject / "synthetic.yaml").write_text("seed: 99\nimage_scale: 1.0\nformat_version: 1\n")
    line = _one_error_line(_mmocap("synth", "S1_Walking", "--short", "--root", "data", "--force", cwd=tmp_path))
    assert "holds notes.txt, which mmocap synth did not make" in line
    assert (subject / "notes.txt").exists()


def _wait_for_fifo_open(pid: int, timeout: float = 30.0) -> None:
    """Wait until process ``pid`` blocks opening a FIFO (its command has started and waits for input)."""
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/wchan") as wchan:
                if wchan.read() in ("wait_for_partner", "fifo_open", "pipe_wait"):  # Linux names of a FIFO open
                    return
        except OSError:
            break
        time.sleep(0.1)
    time.sleep(3.0)  # no /proc/PID/wchan here: give the command time to start


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not os.path.isdir("/proc"), reason="needs FIFOs and /proc")
def test_ctrl_c_prints_one_line_and_exits_130(tmp_path):
    fifo = tmp_path / "calibration.toml"
    os.mkfifo(fifo)  # reading it blocks until a writer comes: a command waiting mid-run
    process = subprocess.Popen([sys.executable, "-m", "mmocap", "calib", "convert", str(fifo), "out.yml"],
                               cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_ENV,
                               preexec_fn=default_sigint)
    try:
        _wait_for_fifo_open(process.pid)
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 130
    assert err.strip().splitlines() == ["interrupted: nothing half-written is left; run the same command again to resume"]
    assert not (tmp_path / "out.yml").exists()


def test_report_on_a_full_disk_is_one_line(tmp_path):
    import matplotlib.font_manager  # noqa: F401 - matplotlib's font cache is written now, not under the limit
    from test_report import _runs_frame

    _runs_frame().to_csv(tmp_path / "runs.csv", index=False)
    line = _one_error_line(_mmocap_limited(500, "report", "runs.csv", cwd=tmp_path))
    assert line.startswith("error: report/") and line.endswith("cannot write: File too large")
    assert not [p for p in tmp_path.rglob(".*")]


def test_an_os_error_no_one_named_is_still_one_line(tmp_path):
    code = (
        "import errno, sys\n"
        "import mmocap.calib, mmocap.cli\n"
        "def full(*args, **kwargs):\n"
        "    raise OSError(errno.ENOSPC, 'No space left on device', 'runs/poses.csv')\n"
        "mmocap.calib.convert = full\n"
        "sys.argv = ['mmocap', 'calib', 'convert', 'a.yml', 'b.yml']\n"
        "mmocap.cli.main()\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=120, env=_ENV)
    assert _one_error_line(result) == "error: runs/poses.csv: No space left on device"
    # A failed write names no file (a library's cache on a full disk): the open file it was writing is named.
    code = code.replace("    raise OSError(errno.ENOSPC, 'No space left on device', 'runs/poses.csv')\n",
                        "    with open('cache.nbi', 'w') as handle:\n        raise OSError(errno.EFBIG, 'File too large')\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=120, env=_ENV)
    assert _one_error_line(result) == "error: cache.nbi: File too large"


# -- numbers that are not numbers, on the command line -----------------------------------------------


@pytest.fixture(scope="module")
def tiny_root(tmp_path_factory):
    """A 10-frame two-camera sequence S1 Walking 1: usable frames 6..10."""
    from mmocap.datasets.synthetic import generate_sequence

    root = tmp_path_factory.mktemp("tiny")
    generate_sequence(root, "S1", "Walking", n_frames=10, seed=0, cameras=["C1", "C2"], image_scale=0.25)
    return root


@pytest.mark.parametrize(("frames", "message"), [
    ("6-99999999999", "'6-99999999999': frames must lie within the usable frames 6..10"),
    ("10-6", "'10-6': the range ends before it starts; write it 6-10"),
    ("6-", "'6-': a range needs its last frame too, e.g. 6-10"),
    ("-5", "expected frame numbers such as 6,10,20 or 6-100, got '-5'"),
    ("4,8", "'4': frames must lie within the usable frames 6..10"),
    ("7,x", "expected frame numbers such as 6,10,20 or 6-100, got '7,x'"),
    (",", "give at least one frame, e.g. 6-10"),
])
def test_masks_frames_are_checked_before_anything_is_built(tiny_root, tmp_path, frames, message):
    from typer.testing import CliRunner

    from mmocap.cli import app
    from mmocap.errors import MmocapError

    out = tmp_path / "masks"
    args = ["masks", str(tiny_root), "S1", "Walking", "--frames", frames, "--out", str(out), "--set", "output.mask_cache=false"]
    result = CliRunner().invoke(app, args)
    assert isinstance(result.exception, MmocapError), result.output
    assert str(result.exception) == f"--frames: {message}"
    assert not out.exists()


def test_masks_frames_take_ranges_lists_and_spaces(tiny_root, tmp_path):
    from typer.testing import CliRunner

    from mmocap.cli import app

    out = tmp_path / "masks"
    args = ["masks", str(tiny_root), "S1", "Walking", "--frames", "9 - 10, 6", "--out", str(out), "--cameras", "C1",
            "--set", "output.mask_cache=false"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == [f"Walking_1_(C1)_{f:05d}.png" for f in (6, 9, 10)]


@pytest.mark.slow
def test_masks_of_a_refined_recording_without_its_run_are_the_first_passs(tiny_recording, tmp_path):
    from typer.testing import CliRunner

    from mmocap.cli import app

    out = tmp_path / "masks"
    args = ["masks", "--frames", "2", "--out", str(out), "--set", "sequence.source=recording",
            "--set", f"sequence.root={tiny_recording}", "--set", "sequence.keypoints=false",
            "--set", f"output.folder={tmp_path / 'no-run'}", "--set", "background.background_frames=8",
            "--set", "background.refine_passes=1"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "these are the first pass's masks" in result.output and len(list(out.iterdir())) == 4  # one per camera


@pytest.mark.parametrize("vertices", ["-5", "0", "-27393"])
def test_bench_vertices_must_be_positive(vertices):
    from typer.testing import CliRunner

    from mmocap.cli import app
    from mmocap.errors import MmocapError

    result = CliRunner().invoke(app, ["bench", "--vertices", vertices, "-s", "numpy"])
    assert isinstance(result.exception, MmocapError), result.output
    assert str(result.exception) == (f"--vertices: must be a positive vertex count (500..200000) or a preset (27k, 20k, 13k), "
                                     f"got {vertices}")


@pytest.mark.parametrize("item", ["tracker.sigma_translation=.inf", "tracker.pso.c1=.inf", "tracker.evaluations=true"])
def test_a_value_that_is_no_number_stops_track_before_the_run_folder_exists(tmp_path, item):
    line = _one_error_line(_mmocap("track", "--set", item, "--out", str(tmp_path / "run"), cwd=tmp_path))
    assert line.startswith(f"error: --set {item}: {item.split('=')[0]}: ")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("text", "message"), [
    (b"", "holds no settings (it is empty or only comments)"),
    (b"# every default\n", "holds no settings (it is empty or only comments)"),
    ("tracker: {seed: 1}\n".encode("utf-16"), "is UTF-16 text; save it as UTF-8"),
    (b"tracker: {seed: 1}\ntracker: {seed: 2}\n", "not valid YAML: line 2, column 1: the key 'tracker' is given twice"),
    (b"output: {folder: 2024-01-01}\n", "output.folder: was read as a date (2024-01-01); quote it ('2024-01-01')"),
])
def test_a_config_file_the_user_did_not_mean_is_one_line_and_runs_nothing(tmp_path, text, message):
    config = tmp_path / "config.yaml"
    config.write_bytes(text)
    line = _one_error_line(_mmocap("track", str(config), cwd=tmp_path))
    assert line.startswith(f"error: {config}: {message}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.yaml"]  # no render, no results/ in the current folder


@pytest.mark.slow
def test_a_recording_tracked_without_keypoints_is_refined_once_by_default(tiny_recording, tmp_path):
    from typer.testing import CliRunner

    from mmocap.cli import app

    out = tmp_path / "run"
    args = ["track", "--recording", str(tiny_recording), "--out", str(out), "--set", "sequence.keypoints=false",
            "--set", "body.vertices=1000", "--set", "tracker.evaluations=80", "--set", "tracker.population=8",
            "--set", "background.background_frames=8", "--set", "sequence.last_frame=8"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    record = json.loads((out / "run.json").read_text())
    assert record["config"]["background"]["refine_passes"] == "auto" and record["background_refinements"] == 1
    assert (out / "previous-pass" / "poses.csv").is_file()
    assert "ms with the previous pass(es), which tracked every frame too" in result.output  # what it cost
