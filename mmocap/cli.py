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

app.command("track")(track)
app.command("bench")(bench)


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
