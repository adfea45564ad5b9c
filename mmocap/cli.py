"""The ``mmocap`` command line: thin Typer commands over the library.

Every command turns its options into a validated config or arguments and calls one library
function. Library errors (:class:`mmocap.errors.MmocapError`) become one line on stderr and exit
status 2. Heavy modules (numba, cma, cv2) are imported inside the commands, so ``mmocap --help``
stays fast and imports neither numba nor cma.
"""

from __future__ import annotations

import sys

import typer

from mmocap.cli_bench import bench
from mmocap.cli_data import data_list, masks, synth
from mmocap.cli_results import calib_app, export, render
from mmocap.cli_sweep import report, sweep
from mmocap.cli_track import track

app = typer.Typer(
    name="mmocap",
    help=(
        "Markerless multi-camera human motion capture: a 39-DOF skinned body fitted to background-"
        "subtraction silhouettes with CMA-ES, with CPU and GPU fitness kernels."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

data_app = typer.Typer(help="Inspect HumanEva-I-layout datasets.", no_args_is_help=True)
data_app.command("list")(data_list)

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
    """Console-script entry point: run the app, mapping library errors to one line and exit 2."""
    from mmocap.errors import MmocapError

    try:
        app()
    except MmocapError as error:
        typer.secho(f"error: {error}", err=True, fg=typer.colors.RED)
        sys.exit(2)
    except KeyboardInterrupt:
        typer.secho("interrupted: finished frames are kept; run the same command again to resume", err=True)
        sys.exit(130)


if __name__ == "__main__":
    main()
