"""``mmocap render``, ``mmocap export`` and ``mmocap calib convert``: results out of a run folder, calibrations in.

Thin Typer commands over :mod:`mmocap.overlay`, :mod:`mmocap.export` and :mod:`mmocap.calib`;
heavy modules are imported inside the commands so that ``mmocap --help`` stays light. Errors are
:class:`mmocap.errors.MmocapError`, which ``mmocap.cli.main`` prints as one line (exit status 2).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def _int_list(text: str | None, option: str) -> list[int] | None:
    """``"10,20,30"`` -> ``[10, 20, 30]``."""
    from mmocap.errors import MmocapError

    if text is None:
        return None
    try:
        values = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise MmocapError(f"expected comma-separated frame numbers such as 10,20,30, got {text!r}", source=option) from None
    if not values:
        raise MmocapError("give at least one frame number", source=option)
    return values


def _name_list(text: str | None) -> list[str] | None:
    return None if text is None else [part.strip() for part in text.split(",") if part.strip()]


def render(
    run: Annotated[Path, typer.Argument(help="Run folder written by mmocap track (poses.csv, errors.csv, run.json).")],
    frames: Annotated[
        str | None, typer.Option(help="Write PNGs of these video frames, e.g. 10,20,30 (no video unless --video).")
    ] = None,
    video: Annotated[
        bool | None,
        typer.Option(
            "--video/--no-video", help="Write the video of every tracked frame (default: only when no --frames are given)."
        ),
    ] = None,
    mosaic: Annotated[bool, typer.Option(help="One image of all cameras per frame instead of one per camera.")] = False,
    cameras: Annotated[str | None, typer.Option(help="Cameras to draw, e.g. C1,C2; all of the run's by default.")] = None,
    out: Annotated[str | None, typer.Option(help="Output folder (default: RUN/render).")] = None,
    format_: Annotated[str, typer.Option("--format", help="Video container: mp4 (mp4v codec) or avi (MJPG).")] = "mp4",
    scale: Annotated[
        float | None, typer.Option(min=0.05, max=4.0, help="Resize factor per camera image (default: 1, or 0.5 in a mosaic).")
    ] = None,
    fps: Annotated[float, typer.Option(help="Video frame rate (HumanEva-I: 60).")] = 60.0,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar and no list of files.")] = False,
) -> None:
    """Draw the tracked body over the input videos: silhouette outline, skeleton, ground truth, error.

    The run's sequence is reopened and its body rebuilt from run.json, so the
    outline is the model that was fitted, projected through each camera's lens
    distortion. Ground-truth joints show as magenta dots where the frame has
    them; the caption reads "frame N  error X mm".
    """
    from mmocap.atomic import output_path
    from mmocap.overlay import render_run

    written = render_run(
        run, None if out is None else output_path(out, "--out"), frames=_int_list(frames, "--frames"), video=video,
        mosaic=mosaic, cameras=_name_list(cameras), container=format_, scale=scale, fps=fps, progress=not quiet,
    )
    if not quiet:
        typer.echo("\n".join(str(path) for path in written))


def export(
    run: Annotated[Path, typer.Argument(help="Run folder written by mmocap track (poses.csv, run.json).")],
    format_: Annotated[
        str, typer.Option("--format", "-f", help="trc (OpenSim markers), bvh (skeleton animation), c3d or csv.")
    ] = "trc",
    out: Annotated[str | None, typer.Option(help="Output file (default: RUN/motion.FORMAT).")] = None,
    units: Annotated[str | None, typer.Option(help="mm, cm or m (default: mm for trc, c3d and csv; cm for bvh).")] = None,
    y_up: Annotated[
        bool,
        typer.Option(
            "--y-up/--z-up", help="Rotate into a Y-up frame (OpenSim, Blender's BVH default): (x, y, z) -> (-y, z, -x)."
        ),
    ] = False,
    rate: Annotated[float, typer.Option(help="Frame rate in Hz written to the file (HumanEva-I video: 60).")] = 60.0,
) -> None:
    """Export a run's motion: the 15 joints as TRC/C3D/CSV markers, or the 16-joint skeleton as BVH.

    Coordinates are the HumanEva world frame (Z up, floor at z = 0) unless
    --y-up. BVH carries the subject's rest offsets and, per frame, the root
    position and each joint's exact local rotation as Zrotation Yrotation
    Xrotation channels (degrees). See docs/export.md.

    Frames: TRC, C3D and CSV carry the video frame numbers. BVH carries none:
    its first motion line is the run's first tracked video frame (6 by default;
    HumanEva's frames 1-5 are unusable), each further line the next video frame,
    and Frame Time is 1/RATE at full precision.

    Blender, File > Import > Motion Capture (.bvh):
    Scale 0.01 for a cm file (1 with --units m);
    Forward Y, Up Z for the default Z-up file (the importer's -Z, Y with --y-up);
    Start Frame = the run's first tracked video frame (first row of poses.csv);
    tick Update Scene FPS (60 Hz from the file) and Update Scene Duration.
    """
    from mmocap.atomic import output_path
    from mmocap.export import export_run

    typer.echo(export_run(run, format_, None if out is None else output_path(out, "--out"), units=units, y_up=y_up, rate=rate))


calib_app = typer.Typer(
    help="Camera calibration files: convert between anipose/Pose2Sim, EasyMocap, HumanEva and OpenCV YAML, and from Qualisys.",
    no_args_is_help=True,
)


@calib_app.command("convert")
def convert(
    source: Annotated[
        Path, typer.Argument(help="Calibration to read: calibration.toml, an EasyMocap folder, a .cal folder, a .yml, "
                             "a Qualisys .qca.txt.")
    ],
    target: Annotated[str, typer.Argument(help="Where to write it (a file, or a folder for easymocap and humaneva).")],
    from_: Annotated[
        str | None, typer.Option("--from", help="anipose, easymocap, humaneva, opencv or qualisys (default: from SOURCE's name).")
    ] = None,
    to: Annotated[str | None, typer.Option(help="anipose, easymocap, humaneva or opencv (default: from TARGET's name).")] = None,
    units: Annotated[
        str,
        typer.Option(
            help="Translation units of an anipose/EasyMocap SOURCE: auto, m, cm or mm. auto = metres, or mm when a "
            "camera is over 100 units from the origin (anipose uses its board's units, usually mm; Pose2Sim metres)."
        ),
    ] = "auto",
    out_units: Annotated[str, typer.Option(help="Translation units written to an anipose/EasyMocap TARGET: m, cm or mm.")] = "m",
    size: Annotated[
        str | None,
        typer.Option(
            help="Image size WIDTHxHEIGHT for files that lack one (HumanEva .cal: 640x480 if not given; EasyMocap without H_/W_)."
        ),
    ] = None,
) -> None:
    """Convert a camera calibration between formats (world -> camera R, t; OpenCV distortion)."""
    from mmocap.atomic import output_path
    from mmocap.calib import convert as convert_calibration
    from mmocap.calib import parse_size

    cameras, written = convert_calibration(source, output_path(target, "TARGET"), from_, to, units=units, out_units=out_units,
                                           size=parse_size(size))
    typer.echo(f"{len(cameras)} camera(s) ({', '.join(cam.name for cam in cameras)}) -> {', '.join(map(str, written))}")
