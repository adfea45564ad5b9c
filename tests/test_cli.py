"""The command line as a user meets it: help, one-line errors, exit codes."""

import subprocess
import sys


def _mmocap(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mmocap.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=120)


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
