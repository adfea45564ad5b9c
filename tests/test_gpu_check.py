"""scripts/gpu_check.sh and its Python steps, without a GPU: the script must not rot between the
rare runs on a GPU machine."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from script_modules import load_script

ROOT = Path(__file__).resolve().parent.parent
GPU_STEPS = ("tests", "stress", "track", "variants", "sanitizer")


gpu_check = load_script("gpu_check")


@pytest.mark.slow
@pytest.mark.skipif(sys.platform == "win32", reason="a bash script")
def test_dry_run_skips_the_gpu_steps_and_writes_the_summary(tmp_path):
    out = tmp_path / "out"
    env = {key: value for key, value in os.environ.items() if key not in ("OUT", "NUMBA_ENABLE_CUDASIM")}
    result = subprocess.run(["bash", str(ROOT / "scripts" / "gpu_check.sh"), "--dry-run", "--out", str(out)],
                            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    steps = dict(line.split("\t")[:2] for line in (out / "steps.tsv").read_text().splitlines())
    for name in GPU_STEPS:
        assert steps[name] in ("skipped: no usable GPU", "skipped: dry run"), name
    assert steps["versions"] == "passed" and steps["bench-p3"] == "passed" and steps["summary"] == "passed"
    bench = json.loads((out / "bench_p3.json").read_text())
    (row,) = bench["rows"]
    markdown = (out / "gpu_check.md").read_text()
    assert f"| 3 | {row['us_per_eval']:.2f} | {row['ms_per_call']:.3f} |" in markdown
    assert (out / "gpu_check.log").read_text().count("skipped") >= len(GPU_STEPS)
    assert sorted(path.name for path in tmp_path.iterdir()) == ["out"], "the script wrote outside its output folder"


def _write_poses(path: Path, rows: list[list[str]]) -> Path:
    header = ["frame", "fitness", "evaluations", "eval_ms", "frame_ms", "root_x", "root_y"]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(",".join(row) for row in [header, *rows]) + "\n")
    return path


def test_same_poses_ignores_timings_and_names_a_changed_pose(tmp_path):
    frame_1, frame_2 = ["1", "0.25", "300"], ["2", "0.26", "300"]
    cuda = _write_poses(tmp_path / "track_cuda" / "poses.csv", [frame_1 + ["4.0", "9", "0.1", "0.2"],
                                                                  frame_2 + ["6.0", "9", "0.1", "0.3"]])
    cpu = _write_poses(tmp_path / "track_threads-simd" / "poses.csv", [frame_1 + ["40.0", "60", "0.1", "0.2"],
                                                                       frame_2 + ["50.0", "70", "0.1", "0.3"]])
    verdict = tmp_path / "track.json"
    assert gpu_check.main(["same-poses", str(cuda), str(cpu), "--json", str(verdict)]) == 0
    assert json.loads(verdict.read_text()) == {
        "same": True,
        "verdict": "all 2 frames equal in every column but eval_ms, frame_ms",
        "fitness_ms": {"track_cuda": 5.0, "track_threads-simd": 45.0},
    }
    moved = _write_poses(tmp_path / "moved" / "poses.csv", [frame_1 + ["4.0", "9", "0.1", "0.2"],
                                                            frame_2 + ["6.0", "9", "0.1", "0.30000001"]])
    assert gpu_check.same_poses(moved, cpu)[:2] == (False, "frame 2 differs in root_y")
    assert gpu_check.same_poses(moved, _write_poses(tmp_path / "short" / "poses.csv", []))[:2] == (False, "2 frames against 0")


def _bench(population: int, rows: dict[str, tuple[float, float]]) -> dict:
    return {
        "machine": {"cpu": "Test CPU", "cores": 16, "python": "3.11", "versions": {"numba": "0.68.1"},
                    "gpu": "NVIDIA H100 80GB HBM3"},
        "settings": {"vertices": [27393], "width": 640, "height": 480, "n_cameras": 7, "population": population},
        "rows": [{"strategy": name, "us_per_eval": us, "ms_per_call": ms} for name, (us, ms) in rows.items()],
    }


def test_summary_has_the_gpu_every_population_and_the_checks(tmp_path):
    (tmp_path / "bench_p15.json").write_text(json.dumps(_bench(15, {"threads-simd": (4.5, 0.47), "cuda": (0.9, 0.095)})))
    (tmp_path / "bench_p500.json").write_text(json.dumps(_bench(500, {"threads-simd": (4.1, 14.4), "cuda": (0.12, 0.42)})))
    (tmp_path / "variants.json").write_text(json.dumps({
        "vertices": 27393, "variants": ["baseline", "int32-index"], "exact": True,
        "registers": {"baseline": [90], "int32-index": [54]},
        "rows": [{"population": 500, "us_per_eval": {"baseline": 0.12, "int32-index": 0.1}, "host_parameters_us_per_pose": 6.5}],
    }))
    track = {"same": True, "verdict": "all 30 frames equal", "fitness_ms": {"track_cuda": 12.5}}
    (tmp_path / "track.json").write_text(json.dumps(track))
    (tmp_path / "steps.tsv").write_text("tests\tpassed\t40\nsanitizer-racecheck\tFAILED (exit 1)\t30\n")
    markdown = gpu_check.summary(tmp_path)
    assert markdown.startswith("## GPU check: NVIDIA H100 80GB HBM3\n")
    assert "| population | threads-simd µs/eval | cuda µs/eval | cuda ms/call |" in markdown
    assert "| 15 | 4.50 | 0.90 | 0.095 |" in markdown and "| 500 | 4.10 | 0.12 | 0.420 |" in markdown
    assert "| 500 | 0.120 | 0.100 | 6.5 |" in markdown and "| registers a thread | 90 | 54 | |" in markdown
    assert "cuda poses equal threads-simd's (all 30 frames equal); fitness time per frame: track_cuda 12.5 ms." in markdown
    assert "| sanitizer-racecheck | FAILED (exit 1) | 30 |" in markdown
    assert ("Goals: cuda at population 500: 0.12 µs per (pose, camera) (goal <= 1); "
            "cuda fitness time per 1500-evaluation frame: 12.5 ms (goal <= 20).") in markdown
