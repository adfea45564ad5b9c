"""``mmocap bench``: time the fitness strategies (the lead registers :func:`bench` on the app).

numpy, numba and the kernels are imported inside the command, so ``mmocap --help`` loads neither.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer


def bench(
    strategy: Annotated[
        list[str],
        typer.Option("--strategy", "-s", help="Strategy to time (repeatable); default: every CPU strategy and "
                     "opencv-triangles, plus the GPU ones when a GPU is present."),
    ] = [],
    vertices: Annotated[
        list[str], typer.Option(help="Body size (repeatable): a count or a preset (27k, 20k, 13k); default: all three presets.")
    ] = [],
    width: Annotated[int, typer.Option(min=8, help="Image width, pixels.")] = 640,
    height: Annotated[int, typer.Option(min=8, help="Image height, pixels.")] = 480,
    cameras: Annotated[int, typer.Option(min=1, max=7, help="Cameras of the HumanEva-like rig.")] = 7,
    population: Annotated[int, typer.Option(min=1, help="Poses per evaluate() call.")] = 15,
    repeats: Annotated[int, typer.Option(min=1, help="Timed calls per strategy and size (slow strategies stop earlier).")] = 20,
    json: Annotated[Optional[Path], typer.Option("--json", help="Also write the results as JSON to PATH.")] = None,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the pose, mask noise and population.")] = 0,
    moving: Annotated[
        list[str],
        typer.Option(help="Also time a population that moves only this part over a static rest of the body (repeatable): "
                     "left-arm, right-arm, left-leg, right-leg, head, left-forearm, or comma-separated joint names."),
    ] = [],
) -> None:
    """Time the fitness strategies: us per (pose, camera) evaluation and speedups, like the paper's Tables 1-2."""
    import json as json_module

    from mmocap import atomic
    from mmocap.bench import moving_joints, run_bench, to_json, to_table
    from mmocap.body import VERTEX_PRESETS
    from mmocap.kernels import BENCH_STRATEGIES, GPU_STRATEGIES, STRATEGIES, check_strategy

    if json is not None:  # refuse an unusable path before the timings, not after
        atomic.check_target(json, source=f"--json ({json})")
    if strategy:
        names = [check_strategy(name, BENCH_STRATEGIES) for name in dict.fromkeys(strategy)]
    else:
        names = [name for name in BENCH_STRATEGIES if name not in GPU_STRATEGIES]
        if _gpu_present():
            names += list(GPU_STRATEGIES)
    sizes = [_vertex_count(value) for value in vertices] or [*VERTEX_PRESETS.values()]
    parts = [moving_joints(part) and part for part in moving]  # checked before any timing
    if parts and not strategy:
        names = [name for name in names if name in STRATEGIES]  # the peer has no static part to hold
    result = run_bench(names, sizes, width=width, height=height, n_cameras=cameras, population=population,
                       repeats=repeats, seed=seed, progress=lambda line: typer.echo(line, err=True), moving=parts)
    typer.echo(to_table(result))
    if json is not None:
        atomic.write_text(json, json_module.dumps(to_json(result), indent=2) + "\n")


def _vertex_count(text: str) -> int:
    """A ``--vertices`` value (a count or a preset name) as a vertex count; MmocapError naming the option."""
    from mmocap.body import MAX_VERTICES, MIN_VERTICES, VERTEX_PRESETS, resolve_vertex_count
    from mmocap.errors import MmocapError

    text = text.strip()
    whole = text.lstrip("+-").isdigit()
    if whole and int(text) <= 0:
        raise MmocapError(f"must be a positive vertex count ({MIN_VERTICES}..{MAX_VERTICES}) or a preset "
                          f"({', '.join(VERTEX_PRESETS)}), got {text}", source="--vertices")
    try:
        return resolve_vertex_count(int(text) if whole else text)
    except MmocapError as error:
        raise MmocapError(str(error).removeprefix(f"{error.source}: "), source="--vertices") from None


def _gpu_present() -> bool:
    """True if the GPU strategies can run here (a device and NVVM; importing numba.cuda only here)."""
    from mmocap.kernels.cuda import cuda_available

    return cuda_available()[0]
