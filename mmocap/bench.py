"""``mmocap bench``: time the fitness strategies on the paper's setting (Tables 1-2).

For each strategy and body size it times whole ``evaluate(population)`` calls on a scene like the
tracker's: the real body resampled to N vertices, seven HumanEva-like cameras at full size
(undistorted, as the tracker's masks are), foreground masks made from the reference silhouette of
a ground-truth pose plus background-subtraction-like noise, and a population of CMA-like
perturbations around that pose. The unit is microseconds per (pose, camera) evaluation: the
median call time over the repeats divided by ``P * C``. The strategies are timed in interleaved
rounds and ratios are taken within one run (shared machines are noisy; absolute CPU times mean
little).

BLAS thread pools are pinned to one thread while timing (threadpoolctl): a multithreaded
OpenBLAS would otherwise compete with the numba threads for the same cores.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from mmocap.errors import MmocapError

# Wall-clock seconds of timed calls per (strategy, body size) beyond which repeats are cut.
TIME_BUDGET_S = 3.0


@dataclasses.dataclass(frozen=True)
class BenchRow:
    """One strategy at one body size.

    ``us_per_eval`` is the median call time over ``repeats`` calls divided by
    ``population * n_cameras``; the speedups divide the ``naive`` / ``numpy`` medians of the same
    body size by this one (``None`` when that strategy was not run). ``first_call_s`` is the
    first ``evaluate`` call, which compiles or loads the numba kernels at the first body size;
    ``setup_s`` building the evaluator and setting the masks. ``moving`` names the moving set
    (a body part or joints) when only it moves over a static rest of the body (``set_static``;
    the population agrees with the static pose elsewhere), None for full-body populations.
    """

    strategy: str
    vertices: int
    repeats: int
    us_per_eval: float
    us_per_eval_min: float
    ms_per_call: float
    speedup_vs_naive: float | None
    speedup_vs_numpy: float | None
    first_call_s: float
    setup_s: float
    moving: str | None = None


@dataclasses.dataclass(frozen=True)
class BenchResult:
    """All rows of a run, the settings they share and the machine they ran on."""

    rows: list[BenchRow]
    settings: dict
    machine: dict

    def row(self, strategy: str, vertices: int, moving: str | None = None) -> BenchRow:
        """The row of ``strategy`` at ``vertices`` (with moving set ``moving``); KeyError if it was not run."""
        for row in self.rows:
            if row.strategy == strategy and row.vertices == vertices and row.moving == moving:
                return row
        raise KeyError((strategy, vertices, moving))


def moving_joints(moving: str) -> tuple[str, ...]:
    """The joints of a ``--moving`` value: a body part (one stage of the hierarchical search,
    :data:`mmocap.plan.BODY_PARTS`) or comma-separated joint names."""
    from mmocap.plan import BODY_PARTS
    from mmocap.skeleton import JOINTS

    if moving in BODY_PARTS:
        return BODY_PARTS[moving]
    names = tuple(name.strip() for name in moving.split(",") if name.strip())
    unknown = [name for name in names if name not in JOINTS]
    if not names or unknown:
        raise MmocapError(f"unknown body part or joint {', '.join(unknown) or repr(moving)}; parts are "
                          f"{', '.join(BODY_PARTS)}, joints {', '.join(JOINTS)}", source="--moving")
    return names


def bench_cameras(width: int = 640, height: int = 480, n_cameras: int = 7):
    """The first ``n_cameras`` HumanEva-like cameras, distortion zeroed, scaled to ``width`` x ``height``."""
    from mmocap.camera import humaneva_like_rig

    rig = humaneva_like_rig()
    if not 1 <= n_cameras <= len(rig):
        raise MmocapError(f"must be within 1..{len(rig)}, got {n_cameras}", source="cameras")
    cameras = []
    for cam in rig[:n_cameras]:
        scale = np.diag([width / cam.width, height / cam.height, 1.0])
        cameras.append(dataclasses.replace(cam, K=scale @ cam.K, dist=np.zeros(5), width=width, height=height))
    return cameras


def ground_truth_pose(body, rng: np.random.Generator) -> np.ndarray:
    """A plausible pose ``(51,) float64``: the rest pose at the volume centre, active joints bent a little."""
    from mmocap.skeleton import DEFAULT_DOF_MASK

    pose = np.zeros(51)
    pose[:3] = body.rest_pivots[0]
    pose[3:] = rng.normal(scale=0.15, size=48) * DEFAULT_DOF_MASK[3:]
    return pose


def noisy_masks(silhouettes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Background-subtraction-like masks from clean ``(C, H, W)`` silhouettes, ``(C, H, W) uint8``.

    Per camera: a morphological close (filled gaps between sparse patches, as a real body is
    solid), a few holes where clothes match the background, a shadow blob under the feet, and
    0.3 % of pixels flipped (sensor noise).
    """
    import cv2

    masks = []
    for silhouette in silhouettes.astype(np.uint8):
        mask = cv2.morphologyEx(silhouette, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        rows, cols = np.nonzero(mask)
        if rows.size:
            for k in rng.integers(rows.size, size=3):
                cv2.circle(mask, (int(cols[k]), int(rows[k])), int(rng.integers(2, 7)), 0, -1)
            centre = (int((cols.min() + cols.max()) / 2), int(rows.max()))
            axes = (max(int((cols.max() - cols.min()) / 2), 1), max(int((rows.max() - rows.min()) / 40), 1))
            cv2.ellipse(mask, centre, axes, 0, 0, 360, 1, -1)
        mask ^= (rng.random(mask.shape) < 0.003).astype(np.uint8)
        masks.append(mask)
    return np.stack(masks)


def bench_scene(n_vertices: int, width: int, height: int, n_cameras: int, population: int, seed: int):
    """The (body, cameras, masks, poses) every strategy is timed on at one body size."""
    from mmocap.body import load_body
    from mmocap.kernels.base import Scene, projection_parameters
    from mmocap.kernels.reference import render_silhouette

    body = load_body(n_vertices)
    cameras = bench_cameras(width, height, n_cameras)
    rng = np.random.default_rng(seed)
    truth = ground_truth_pose(body, rng)
    scene = Scene.from_body(body, cameras)
    params = projection_parameters(truth[None], scene)
    silhouettes = np.stack([render_silhouette(params, scene, 0, c) for c in range(n_cameras)])
    masks = noisy_masks(silhouettes, rng)
    # CMA-ES late in a frame: a few cm and a few degrees around the optimum, on the active DOFs.
    from mmocap.skeleton import DEFAULT_DOF_MASK

    scale = np.where(np.arange(51) < 3, 0.03, 0.06) * DEFAULT_DOF_MASK
    poses = truth + rng.normal(size=(population, 51)) * scale
    return body, cameras, masks, poses


def _held_population(poses: np.ndarray, joints) -> np.ndarray:
    """``poses`` (P, 51) with every parameter that places a joint outside ``joints`` (and their
    descendants) copied from pose 0, as a stage of the hierarchical search samples them."""
    from mmocap.kernels.base import moving_closure, static_parameters

    held = poses.copy()
    fixed = static_parameters(moving_closure(joints))
    held[:, fixed] = poses[0, fixed]
    return held


def _time_rounds(evaluators: dict, inputs: dict, repeats: int, budget_s: float) -> dict:
    """Wall times of warm ``evaluate`` calls on ``inputs[key]``, taken in rounds: one call of each evaluator per round.

    Interleaving puts every strategy's calls in the same stretch of time, so load from other
    processes on a shared machine hits them alike and the ratios stay meaningful. A strategy
    stops after ``repeats`` calls, or once its calls have taken ``budget_s`` seconds.
    """
    times: dict = {key: [] for key in evaluators}
    while True:
        active = [key for key, spent in times.items() if len(spent) < repeats and (not spent or sum(spent) < budget_s)]
        if not active:
            return times
        for key in active:
            start = time.perf_counter()
            evaluators[key].evaluate(inputs[key])
            times[key].append(time.perf_counter() - start)


def run_bench(
    strategies: Sequence[str],
    vertices: Sequence[int] | None = None,
    width: int = 640,
    height: int = 480,
    n_cameras: int = 7,
    population: int = 15,
    repeats: int = 20,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    budget_s: float = TIME_BUDGET_S,
    moving: Sequence[str] = (),
) -> BenchResult:
    """Time ``strategies`` at each body size in ``vertices``.

    Parameters
    ----------
    strategies : sequence of str
        Names from ``mmocap.kernels.BENCH_STRATEGIES``.
    vertices : sequence of int, optional
        Body sizes; the paper's three (:data:`mmocap.body.VERTEX_PRESETS`) when omitted.
    width, height, n_cameras, population : int
        Image size, cameras (of the HumanEva-like rig) and poses per ``evaluate`` call.
    repeats : int
        Timed calls per (strategy, body size), taken in interleaved rounds; slow strategies stop
        earlier, after ``budget_s`` seconds of calls (at least one timed call besides the first).
    seed : int
        Seed of the ground-truth pose, the mask noise and the population.
    progress : callable, optional
        Called with one line of text after each measurement.
    moving : sequence of str
        Moving sets (:func:`moving_joints`) also timed, each with the rest of the body static at
        the ground-truth pose: a row per strategy, size and set besides the full-body row.

    Returns
    -------
    BenchResult
    """
    from threadpoolctl import threadpool_limits

    from mmocap.body import VERTEX_PRESETS
    from mmocap.kernels import BENCH_STRATEGIES, GPU_STRATEGIES, check_strategy, make_evaluator

    vertices = tuple(VERTEX_PRESETS.values()) if vertices is None else vertices

    strategies = [check_strategy(name, BENCH_STRATEGIES) for name in strategies]
    if not strategies:
        raise MmocapError("name at least one strategy", source="strategy")
    if repeats < 1 or population < 1 or width < 1 or height < 1:
        raise MmocapError("repeats, population, width and height must be positive")
    moving = list(dict.fromkeys(moving))
    parts = {part: moving_joints(part) for part in moving}
    if parts and "opencv-triangles" in strategies:
        raise MmocapError("opencv-triangles has no static part to hold; leave it out with --moving", source="--moving")
    rows: list[BenchRow] = []
    with threadpool_limits(limits=1, user_api="blas"):
        for n_vertices in vertices:
            body, cameras, masks, poses = bench_scene(int(n_vertices), width, height, n_cameras, population, seed)
            # Keys (strategy, moving set or None); a moving set's population varies only the
            # parameters that place its joints and their descendants.
            evaluators, first, setup, inputs = {}, {}, {}, {}
            for key in [(name, part) for part in (None, *parts) for name in strategies]:
                name, part = key
                inputs[key] = poses if part is None else _held_population(poses, parts[part])
                start = time.perf_counter()
                evaluators[key] = make_evaluator(name, body, cameras)
                evaluators[key].set_masks(masks)
                if part is not None:
                    evaluators[key].set_static(inputs[key][0], parts[part])
                setup[key] = time.perf_counter() - start
                start = time.perf_counter()
                evaluators[key].evaluate(inputs[key])  # compiles or loads the kernels on the first size
                first[key] = time.perf_counter() - start
            timings = _time_rounds(evaluators, inputs, repeats, budget_s)
            medians = {key: float(np.median(times)) for key, times in timings.items()}
            if progress is not None:
                for (name, part), median in medians.items():
                    per_eval = median / (population * n_cameras) * 1e6
                    label = name if part is None else f"{name} ({part} moving)"
                    progress(f"{label} @ {n_vertices} vertices: {per_eval:.1f} us/eval ({len(timings[name, part])} calls)")
            for key in evaluators:
                (name, part), times, median = key, timings[key], medians[key]
                rows.append(BenchRow(
                    strategy=name, vertices=int(n_vertices), repeats=len(times),
                    us_per_eval=median / (population * n_cameras) * 1e6,
                    us_per_eval_min=min(times) / (population * n_cameras) * 1e6,
                    ms_per_call=median * 1e3,
                    speedup_vs_naive=medians["naive", part] / median if ("naive", part) in medians else None,
                    speedup_vs_numpy=medians["numpy", part] / median if ("numpy", part) in medians else None,
                    first_call_s=first[key], setup_s=setup[key], moving=part,
                ))
    settings = {"vertices": [int(n) for n in vertices], "width": width, "height": height, "n_cameras": n_cameras,
                "population": population, "repeats": repeats, "seed": seed, "budget_s": budget_s,
                "moving": {part: list(joints) for part, joints in parts.items()}}
    return BenchResult(rows=rows, settings=settings, machine=_machine(any(s in GPU_STRATEGIES for s in strategies)))


def _machine(gpu: bool) -> dict:
    import numba

    from mmocap.machine import machine_info

    info = dict(machine_info())
    info["numba_threads"] = numba.get_num_threads()
    try:
        info["threading_layer"] = numba.threading_layer()
    except ValueError:  # no parallel kernel has run in this process
        info["threading_layer"] = None
    info["blas_threads"] = 1
    if gpu:
        from mmocap.kernels.cuda import device_names

        info["gpu"] = ", ".join(device_names()) or None
    return info


def to_json(result: BenchResult) -> dict:
    """The result as plain JSON-serialisable data: ``machine``, ``settings``, ``rows`` and ``first_call_s``."""
    first: dict[str, float] = {}
    for row in result.rows:
        first.setdefault(row.strategy, row.first_call_s)
    return {
        "machine": result.machine,
        "settings": result.settings,
        "unit": "microseconds per (pose, camera) evaluation, median over repeats",
        "rows": [dataclasses.asdict(row) for row in result.rows],
        "first_call_s": first,
    }


def _ratio(value: float | None) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.1f}x"


def to_table(result: BenchResult) -> str:
    """A Markdown table like the paper's Tables 1-2: µs per evaluation and speedups, per body size."""
    m, s = result.machine, result.settings
    keys = list(dict.fromkeys((row.strategy, row.moving) for row in result.rows))
    sizes = list(dict.fromkeys(row.vertices for row in result.rows))
    lines = [
        f"Machine: {m.get('cpu')}, {m.get('cores')} cores, numba {m.get('versions', {}).get('numba')} "
        f"({m.get('numba_threads')} threads, {m.get('threading_layer') or 'no'} threading layer), BLAS pinned to 1 thread"
        + (f", GPU {m['gpu']}" if m.get("gpu") else ""),
        f"Setting: {s['width']}x{s['height']}, {s['n_cameras']} cameras, population {s['population']}; "
        "us per (pose, camera) evaluation = median call time / (P * C); x = speedup in the same run.",
        "",
        "| strategy | " + " | ".join(f"{n} vertices: us/eval | x naive | x numpy" for n in sizes) + " | first call (s) |",
        "| --- | " + " | ".join("---: | ---: | ---:" for _ in sizes) + " | ---: |",
    ]
    for name, part in keys:
        cells = []
        first = None
        for n in sizes:
            try:
                row = result.row(name, n, part)
            except KeyError:
                cells.append("- | - | -")
                continue
            first = row.first_call_s if first is None else first
            cells.append(f"{row.us_per_eval:.1f} | {_ratio(row.speedup_vs_naive)} | {_ratio(row.speedup_vs_numpy)}")
        label = name if part is None else f"{name}, {part} moving"
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {first:.2f} |")
    return "\n".join(lines)
