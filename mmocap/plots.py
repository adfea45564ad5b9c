"""Figures of one tracked run: error and fitness per frame, as PNGs beside its CSVs.

Drawn with matplotlib's object API on the Agg canvas (no pyplot state, no display needed) and
written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mmocap import atomic

ERROR_FIGURE = "error_per_frame.png"
FITNESS_FIGURE = "fitness_per_frame.png"


def _figure():
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8.0, 3.6), dpi=120, layout="constrained")
    FigureCanvasAgg(figure)
    return figure, figure.add_subplot()


def _save(figure, path: Path) -> Path:
    with atomic.atomic_path(path) as tmp:
        figure.savefig(tmp, format="png")
    return path


def error_figure(frames: np.ndarray, error_mm: np.ndarray, per_joint_mm: np.ndarray, path: Path, title: str) -> Path:
    """Plot Eq. 8's error per frame, with the band between the best and worst joint.

    Parameters
    ----------
    frames : (F,) int64
    error_mm : (F,) float64
        NaN where the frame has no ground truth (left as gaps).
    per_joint_mm : (F, J) float64
    path : Path
    title : str
    """
    figure, axes = _figure()
    if per_joint_mm.size:
        known = np.isfinite(per_joint_mm).any(axis=1)
        low, high = np.full(len(frames), np.nan), np.full(len(frames), np.nan)
        low[known] = np.nanmin(per_joint_mm[known], axis=1)
        high[known] = np.nanmax(per_joint_mm[known], axis=1)
        axes.fill_between(frames, low, high, color="tab:blue", alpha=0.15, linewidth=0, label="best to worst joint")
    # Markers keep an isolated frame with ground truth visible between gaps.
    axes.plot(frames, error_mm, color="tab:blue", linewidth=1.5, marker=".", markersize=3, label="mean over joints (Eq. 8)")
    mean = float(np.nanmean(error_mm))
    axes.axhline(mean, color="tab:red", linewidth=1.0, linestyle="--", label=f"run mean {mean:.1f} mm")
    axes.set_xlabel("video frame")
    axes.set_ylabel("joint error (mm)")
    axes.set_ylim(bottom=0.0)
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.legend(loc="upper left", fontsize="small")
    return _save(figure, path)


def fitness_figure(frames: np.ndarray, fitness: np.ndarray, path: Path, title: str) -> Path:
    """Plot the best fitness (Eqs. 6-7, 0 = perfect overlap) reached per frame, ``(F,)`` each."""
    figure, axes = _figure()
    axes.plot(frames, fitness, color="tab:green", linewidth=1.5, label="best fitness of the frame")
    axes.axhline(
        float(np.mean(fitness)), color="tab:red", linewidth=1.0, linestyle="--", label=f"run mean {np.mean(fitness):.4f}"
    )
    axes.set_xlabel("video frame")
    axes.set_ylabel("fitness (Eq. 7)")
    axes.set_ylim(bottom=0.0)
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.legend(loc="upper left", fontsize="small")
    return _save(figure, path)


def track_figures(run_folder: str | Path) -> list[Path]:
    """Write ``error_per_frame.png`` and ``fitness_per_frame.png`` into a run folder.

    The error figure is skipped when no frame of the run has ground truth.

    Parameters
    ----------
    run_folder : str or Path
        A folder written by ``mmocap track`` (``poses.csv``, optionally ``errors.csv``).

    Returns
    -------
    list of Path
        The figures written.

    Raises
    ------
    MmocapError
        ``poses.csv`` is missing or holds no frame.
    """
    from mmocap.run_folder import read_errors, read_poses

    folder = Path(run_folder)
    poses = read_poses(folder)
    written = []
    errors = read_errors(folder)
    if errors is not None and np.isfinite(errors.error_mm).any():
        title = f"{folder.name}: error per frame ({int(np.isfinite(errors.error_mm).sum())} frames with ground truth)"
        written.append(error_figure(errors.frames, errors.error_mm, errors.per_joint_mm, folder / ERROR_FIGURE, title))
    title = f"{folder.name}: fitness per frame ({int(np.median(poses.evaluations))} evaluations per frame)"
    written.append(fitness_figure(poses.frames, poses.fitness, folder / FITNESS_FIGURE, title))
    return written
