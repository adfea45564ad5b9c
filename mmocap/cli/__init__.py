"""The ``mmocap`` command line: thin Typer commands over the library.

Every command turns its options into a validated config or arguments and calls one library
function. Library errors (:class:`mmocap.errors.MmocapError`) become one line on stderr and exit
status 2. Heavy modules (numba, cma, cv2) are imported inside the commands, so ``mmocap --help``
stays fast and imports neither numba nor cma.
"""

from __future__ import annotations

import io
import os
import sys

import typer

from mmocap.cli.bench import bench
from mmocap.cli.data import data_fetch, data_list, masks, synth
from mmocap.cli.results import calib_app, export, render
from mmocap.cli.sweep import report, sweep
from mmocap.cli.track import track

app = typer.Typer(
    name="mmocap",
    help=(
        "Markerless multi-camera human motion capture: a 39-DOF skinned body fitted to background-"
        "subtraction silhouettes with PSO or CMA-ES, with CPU and GPU fitness kernels."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

data_app = typer.Typer(help="Inspect HumanEva-I-layout datasets; fetch public recordings.", no_args_is_help=True)
data_app.command("list")(data_list)
data_app.command("fetch")(data_fetch)

app.command("track")(track)
app.command("sweep")(sweep)
app.command("report")(report)
app.command("bench")(bench)
app.command("synth")(synth)
app.command("masks")(masks)
app.command("render")(render)
app.command("export")(export)
app.add_typer(data_app, name="data")
app.add_typer(calib_app, name="calib")


def main() -> None:
    """Console-script entry point: run the app, mapping failures to one line on stderr.

    Library errors (:class:`mmocap.errors.MmocapError`) and, as a last resort, any ``OSError`` the
    library did not name give exit status 2; Ctrl-C gives 130 with one line saying what is kept.
    """
    from mmocap.errors import MmocapError

    # OpenCV's warnings (a warning per frame its video writer could not write, on a full disk) would
    # bury the one line below; the commands check OpenCV's results themselves. Set before cv2 loads.
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
    try:
        app()
    except SystemExit as exit_:
        # Typer turns Ctrl-C into a silent exit 130 before the handler below could see it.
        if exit_.code == 130:
            _interrupted()
        raise
    except KeyboardInterrupt:
        _interrupted()
        sys.exit(130)
    except MmocapError as error:
        typer.secho(f"error: {error}", err=True, fg=typer.colors.RED)
        sys.exit(2)
    except OSError as error:
        from mmocap.atomic import describe

        where = _file_of(error)
        typer.secho(f"error: {where + ': ' if where else ''}{describe(error)}", err=True, fg=typer.colors.RED)
        sys.exit(2)


def _file_of(error: OSError) -> str | None:
    """The file an OSError is about: its own file name, else an open file where it was raised.

    A failed ``write`` names no file (a full disk under a library's cache, say); the file object
    it was called on is then a local of the innermost frame.
    """
    for name in (error.filename, error.filename2):
        if name is not None:
            return str(name)
    frame = error.__traceback__
    while frame is not None and frame.tb_next is not None:
        frame = frame.tb_next
    if frame is None:
        return None
    for value in frame.tb_frame.f_locals.values():
        if isinstance(value, io.IOBase) and isinstance(getattr(value, "name", None), str):
            return value.name
    return None


def _interrupted() -> None:
    typer.secho("interrupted: nothing half-written is left; run the same command again to resume", err=True)


if __name__ == "__main__":
    main()
