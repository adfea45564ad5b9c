"""The Python steps of ``scripts/gpu_check.sh``: kernel variants timed side by side, the poses check
of the tracking step, and the Markdown summary of everything the check measured.

Usage (from the repository root)::

    python scripts/gpu_check.py variants OUT/variants.json [--vertices N] [--populations 15 100 500]
    python scripts/gpu_check.py same-poses RUN_A/poses.csv RUN_B/poses.csv
    python scripts/gpu_check.py summary OUT

Exit status 0 on success, 1 when a check fails (variants whose counts differ, poses that differ),
2 on bad arguments.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

from mmocap import atomic

VARIANTS = ("baseline", "int32-index", "one-fence", "registers-64", "shared-tile", "int32-index,one-fence")
# poses.csv columns that hold timings, not results: they may differ between strategies.
TIMING_COLUMNS = ("eval_ms", "frame_ms")


def time_variants(vertices: int, populations: list[int], variants: list[str], repeats: int, budget_s: float) -> dict:
    """µs per (pose, camera) of each ``cuda`` kernel variant, timed in interleaved rounds at each population.

    Also the host's share (``base.projection_parameters`` alone, µs a pose), each variant's
    registers a thread, and whether every variant's counts equal the baseline's.
    """
    from mmocap.bench import _time_rounds, bench_scene
    from mmocap.kernels.base import projection_parameters
    from mmocap.kernels.cuda import CudaEvaluator, device_names

    body, cameras, masks, poses = bench_scene(vertices, 640, 480, 7, max(populations), seed=0)
    evaluators = {name: CudaEvaluator(body, cameras, variant=name) for name in variants}
    for evaluator in evaluators.values():
        evaluator.set_masks(masks)
    scene = next(iter(evaluators.values())).scene
    rows, exact = [], True
    for n in populations:
        batch = poses[:n]
        counts = {name: evaluator.counts(batch) for name, evaluator in evaluators.items()}  # also grows the scratch
        baseline = counts[variants[0]]
        exact &= all(np.array_equal(c[0], baseline[0]) and np.array_equal(c[1], baseline[1]) for c in counts.values())
        times = _time_rounds(evaluators, batch, repeats, budget_s)
        start = time.perf_counter()
        for _ in range(repeats):
            projection_parameters(batch, scene)
        host_s = (time.perf_counter() - start) / repeats
        rows.append({
            "population": n,
            "us_per_eval": {name: float(np.median(t)) / (n * scene.n_cameras) * 1e6 for name, t in times.items()},
            "host_parameters_us_per_pose": host_s / n * 1e6,
        })
    registers = {}
    for name, evaluator in evaluators.items():
        try:
            registers[name] = sorted(set(evaluator._workers[0]._kernel.get_regs_per_thread().values()))
        except AttributeError:  # the simulator has no registers
            registers[name] = None
    return {"gpu": ", ".join(device_names()), "vertices": vertices, "n_cameras": scene.n_cameras, "variants": variants,
            "registers": registers, "exact": bool(exact), "rows": rows}


def _read_poses(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open(newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    if not rows:
        raise ValueError(f"{path}: empty")
    return rows[0], rows[1:]


def same_poses(path_a: Path, path_b: Path) -> tuple[bool, str, dict]:
    """Whether two runs' ``poses.csv`` agree in every column but the timings, with a one-line verdict.

    Returns
    -------
    same : bool
    verdict : str
    fitness_ms : dict
        Mean ``eval_ms`` (fitness time per frame) of each file, keyed by its path.
    """
    header_a, rows_a = _read_poses(path_a)
    header_b, rows_b = _read_poses(path_b)
    if header_a != header_b:
        return False, "the two poses.csv have different columns", {}
    keep = [k for k, name in enumerate(header_a) if name not in TIMING_COLUMNS]
    eval_ms = header_a.index("eval_ms") if "eval_ms" in header_a else None
    fitness_ms = {}
    for path, rows in ((path_a, rows_a), (path_b, rows_b)):
        if eval_ms is not None and rows:
            fitness_ms[str(path)] = float(np.mean([float(row[eval_ms]) for row in rows]))
    if len(rows_a) != len(rows_b):
        return False, f"{len(rows_a)} frames against {len(rows_b)}", fitness_ms
    for row_a, row_b in zip(rows_a, rows_b):
        differing = [header_a[k] for k in keep if row_a[k] != row_b[k]]
        if differing:
            return False, f"frame {row_a[0]} differs in {', '.join(differing[:5])}", fitness_ms
    return True, f"all {len(rows_a)} frames equal in every column but {', '.join(TIMING_COLUMNS)}", fitness_ms


def _bench_table(results: list[dict]) -> list[str]:
    """µs per (pose, camera) of each strategy (columns) at each population (rows) of the bench JSON files."""
    strategies = list(dict.fromkeys(row["strategy"] for result in results for row in result["rows"]))
    lines = [
        "| population | " + " | ".join(f"{name} µs/eval" for name in strategies) + " | "
        + " | ".join(f"{name} ms/call" for name in strategies if name != "threads-simd") + " |",
        "| ---: | " + " | ".join("---:" for name in strategies) + " | "
        + " | ".join("---:" for name in strategies if name != "threads-simd") + " |",
    ]
    for result in sorted(results, key=lambda r: r["settings"]["population"]):
        rows = {row["strategy"]: row for row in result["rows"]}
        per_eval = [f"{rows[name]['us_per_eval']:.2f}" if name in rows else "-" for name in strategies]
        per_call = [f"{rows[name]['ms_per_call']:.3f}" if name in rows else "-" for name in strategies if name != "threads-simd"]
        lines.append(f"| {result['settings']['population']} | " + " | ".join(per_eval) + " | " + " | ".join(per_call) + " |")
    return lines


def _variant_table(variants: dict) -> list[str]:
    names = variants["variants"]
    lines = [
        "| population | " + " | ".join(names) + " | host parameters µs/pose |",
        "| ---: | " + " | ".join("---:" for _ in names) + " | ---: |",
    ]
    for row in variants["rows"]:
        cells = [f"{row['us_per_eval'][name]:.3f}" for name in names]
        lines.append(f"| {row['population']} | " + " | ".join(cells) + f" | {row['host_parameters_us_per_pose']:.1f} |")
    registers = [", ".join(map(str, variants["registers"][name])) if variants["registers"].get(name) else "-" for name in names]
    lines.append("| registers a thread | " + " | ".join(registers) + " | |")
    return lines


def _goals(benches: list[dict], out: Path) -> list[str]:
    """Issue 15's targets against what was measured (nothing when neither was)."""
    goals = []
    for result in benches:
        row = next((row for row in result["rows"] if row["strategy"] == "cuda"), None)
        if row is not None and result["settings"]["population"] == 500:
            goals.append(f"cuda at population 500: {row['us_per_eval']:.2f} µs per (pose, camera) (goal <= 1)")
    if (out / "track.json").exists():
        fitness_ms = json.loads((out / "track.json").read_text(encoding="utf-8")).get("fitness_ms", {})
        if "track_cuda" in fitness_ms:
            goals.append(f"cuda fitness time per 1500-evaluation frame: {fitness_ms['track_cuda']:.1f} ms (goal <= 20)")
    return ["", "Goals: " + "; ".join(goals) + "."] if goals else []


def summary(out: Path) -> str:
    """The check's results as Markdown, ready for ``docs/benchmarks.md``: machine, tables, checks."""
    lines = []
    steps_file = out / "steps.tsv"
    steps = [line.split("\t") for line in steps_file.read_text(encoding="utf-8").splitlines()] if steps_file.exists() else []
    benches = [json.loads(path.read_text(encoding="utf-8")) for path in sorted(out.glob("bench_p*.json"))]
    machine = benches[0]["machine"] if benches else {}
    gpu = next((b["machine"].get("gpu") for b in benches if b["machine"].get("gpu")), None)
    lines.append(f"## GPU check: {gpu or 'no GPU'}")
    lines.append("")
    if machine:
        versions = machine.get("versions", {})
        lines.append(f"Host: {machine.get('cpu')}, {machine.get('cores')} cores; numba {versions.get('numba')}, "
                     f"numpy {versions.get('numpy')}, Python {machine.get('python')}.")
    if (out / "versions.txt").exists():
        versions_text = (out / "versions.txt").read_text(encoding="utf-8")
        lines.extend(line.replace("cuda:", "CUDA:", 1) for line in versions_text.splitlines() if line.startswith("cuda:"))
    if benches:
        s = benches[0]["settings"]
        lines += ["", f"`mmocap bench`: {s['vertices'][0]} vertices, {s['width']}x{s['height']}, {s['n_cameras']} cameras; "
                  "µs per (pose, camera) = median call time / (P * C), ms per `evaluate` call.", ""]
        lines += _bench_table(benches)
    if (out / "variants.json").exists():
        variants = json.loads((out / "variants.json").read_text(encoding="utf-8"))
        lines += ["", f"`cuda` kernel variants, µs per (pose, camera), timed in interleaved rounds at {variants['vertices']} "
                  f"vertices; counts {'identical' if variants['exact'] else 'NOT identical'} across variants; "
                  "host parameters = `base.projection_parameters` alone.", ""]
        lines += _variant_table(variants)
    if (out / "track.json").exists():
        track = json.loads((out / "track.json").read_text(encoding="utf-8"))
        fitness = ", ".join(f"{name} {ms:.1f} ms" for name, ms in track.get("fitness_ms", {}).items())
        lines += ["", f"`mmocap track` (short S1_Walking): cuda poses {'equal' if track['same'] else 'DIFFER from'} "
                  f"threads-simd's ({track['verdict']}); fitness time per frame: {fitness or '-'}."]
    lines += _goals(benches, out)
    if steps:
        lines += ["", "| step | result | seconds |", "| --- | --- | ---: |"]
        lines += [f"| {name} | {result} | {seconds} |" for name, result, seconds in steps]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    variants = commands.add_parser("variants", help="time the cuda kernel variants side by side")
    variants.add_argument("json", type=Path)
    variants.add_argument("--vertices", type=int, default=27393)
    variants.add_argument("--populations", type=int, nargs="+", default=[15, 100, 500])
    variants.add_argument("--variants", nargs="+", default=list(VARIANTS))
    variants.add_argument("--repeats", type=int, default=20)
    variants.add_argument("--budget-s", type=float, default=2.0)
    poses = commands.add_parser("same-poses", help="compare two runs' poses.csv (timings aside)")
    poses.add_argument("a", type=Path)
    poses.add_argument("b", type=Path)
    poses.add_argument("--json", type=Path, help="also write the verdict here")
    report = commands.add_parser("summary", help="write OUT/gpu_check.md from the check's files")
    report.add_argument("out", type=Path)
    args = parser.parse_args(argv)

    if args.command == "variants":
        result = time_variants(args.vertices, args.populations, args.variants, args.repeats, args.budget_s)
        atomic.write_text(args.json, json.dumps(result, indent=2) + "\n")
        print("\n".join(_variant_table(result)))
        print("counts identical across variants:", result["exact"])
        return 0 if result["exact"] else 1
    if args.command == "same-poses":
        same, verdict, fitness_ms = same_poses(args.a, args.b)
        print(("same poses: " if same else "POSES DIFFER: ") + verdict)
        if args.json is not None:
            named = {Path(path).parent.name: ms for path, ms in fitness_ms.items()}
            atomic.write_text(args.json, json.dumps({"same": same, "verdict": verdict, "fitness_ms": named}, indent=2) + "\n")
        return 0 if same else 1
    text = summary(args.out)
    atomic.write_text(args.out / "gpu_check.md", text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
