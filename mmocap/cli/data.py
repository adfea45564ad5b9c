"""``mmocap synth``, ``mmocap data list`` and ``mmocap masks``: making and inspecting sequences.

Thin Typer command functions over :mod:`mmocap.datasets` and :mod:`mmocap.background`, registered
by ``mmocap.cli``. Heavy modules (numba, cv2) are imported inside the commands so that
``mmocap --help`` stays light. Bad input raises :class:`mmocap.errors.MmocapError`, which
``mmocap.cli.main`` prints as one line (exit status 2).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated

import typer

from mmocap.datasets import BUILTIN_SEQUENCES
from mmocap.errors import MmocapError


def synth(
    name: Annotated[list[str] | None, typer.Argument(help="Built-in sequences to make (default: all six).")] = None,
    root: Annotated[Path, typer.Option(help="Dataset root; short sequences go to ROOT/short.")] = Path("data/sequences"),
    short: Annotated[bool, typer.Option(help="Short sequences (30 frames), as the tests use.")] = False,
    frames: Annotated[
        int | None, typer.Option(min=10, help="Video frames per sequence (default 300, or 30 with --short).")
    ] = None,
    seed: Annotated[int, typer.Option(min=0, help="Seed of scene, motion variations and noise (same seed, same bytes).")] = 0,
    bvh: Annotated[Path | None, typer.Option(help="Play this BVH file instead of the built-in motion.")] = None,
    force: Annotated[bool, typer.Option(help="Regenerate complete sequences too (wipes a subject folder synth made with "
                                        "another seed; never one holding other files).")] = False,
) -> None:
    """Render synthetic HumanEva-I-like sequences with ground truth (skips the complete ones)."""
    names = list(name) if name else list(BUILTIN_SEQUENCES)
    unknown = [n for n in names if n not in BUILTIN_SEQUENCES]
    if unknown:
        builtins = ", ".join(BUILTIN_SEQUENCES)
        raise MmocapError(f"unknown sequence(s) {', '.join(unknown)}; built-ins are {builtins}", source="NAME")
    if bvh is not None and not bvh.is_file():
        raise MmocapError("BVH file not found", source=bvh)
    from mmocap.datasets import synthetic

    for sequence in names:
        out = synthetic.ensure_sequence(sequence, root, short, frames=frames, seed=seed, bvh=bvh, force=force, progress=True)
        typer.echo(f"{sequence}: {out / sequence.split('_')[0]}")


def data_list(
    root: Annotated[Path, typer.Argument(help="Folder holding subject folders (S1, S2, ...).")] = Path("data/sequences"),
) -> None:
    """List the subjects, actions/trials, cameras and frame counts found under ROOT (HumanEva-I layout).

    Frame counts are those that decode: a video cut short (a killed copy or render) shows as truncated.
    """
    from mmocap.datasets.listing import list_trials

    listings = list_trials(root)
    for listing in listings:
        typer.echo(listing.line())
    if not listings:
        typer.echo(f"no sequences under {root} (expected <subject>/Image_Data/<Action>_<Trial>_(<Camera>).avi)")


def _frame_numbers(text: str | None, usable) -> list[int]:
    """``"6,10,20"`` or ``"6-100"`` (inclusive) -> frame numbers, checked against the usable ones.

    Each part is checked before a range is expanded, so that ``6-99999999999`` is refused at once
    rather than built; a range that ends before it starts (``10-6``) or lacks an end (``6-``)
    says so.
    """
    if text is None:
        return [int(f) for f in usable]
    first, last = int(usable[0]), int(usable[-1])
    numbers: set[int] = set()
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        match = re.fullmatch(r"(\d+)(?:\s*-\s*(\d*))?", part)
        if match is None:
            raise MmocapError(f"expected frame numbers such as 6,10,20 or 6-100, got {text!r}", source="--frames")
        lo = int(match[1])
        if match[2] == "":
            raise MmocapError(f"{part!r}: a range needs its last frame too, e.g. {lo}-{last}", source="--frames")
        hi = lo if match[2] is None else int(match[2])
        if hi < lo:
            raise MmocapError(f"{part!r}: the range ends before it starts; write it {hi}-{lo}", source="--frames")
        if lo < first or hi > last:
            raise MmocapError(f"{part!r}: frames must lie within the usable frames {first}..{last}", source="--frames")
        numbers.update(range(lo, hi + 1))
    if not numbers:
        raise MmocapError(f"give at least one frame, e.g. {first}-{last}", source="--frames")
    return sorted(numbers)


def masks(
    root: Annotated[Path, typer.Argument(help="Dataset root holding the subject folder.")],
    subject: Annotated[str, typer.Argument(help="Subject, e.g. S1.")],
    action: Annotated[str, typer.Argument(help="Action, e.g. Walking.")],
    trial: Annotated[int, typer.Argument(min=1, help="Trial number.")] = 1,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("masks"),
    frames: Annotated[str | None, typer.Option(help="Frames, e.g. 6,50,100 or 6-100 (default: every usable frame).")] = None,
    png: Annotated[
        bool, typer.Option("--png/--video", help="One PNG per camera and frame, or one mask video per camera.")
    ] = True,
    cameras: Annotated[str | None, typer.Option(help="Cameras, e.g. C1,C2 (default: all the sequence has).")] = None,
    undistort: Annotated[bool, typer.Option(help="Undistort the masks into the pinhole image the tracker uses.")] = True,
    config: Annotated[
        Path | None,
        typer.Option(help="Track config whose background and mask-cache settings to use (default: the built-in one)."),
    ] = None,
    set_: Annotated[list[str], typer.Option("--set", help="Override a config key, e.g. --set background.erode=1.")] = [],
    detection_rate: Annotated[float | None, typer.Option(help="Shortcut for --set background.detection_rate=R.")] = None,
) -> None:
    """Write the Horprasert foreground masks of a sequence (white = foreground) for a look: the
    masks the tracker sees with the same config, read from (or added to) the same mask cache."""
    from mmocap import atomic
    from mmocap.config import load_track_config
    from mmocap.datasets.humaneva import open_sequence
    from mmocap.mask_cache import open_masks, write_mask_files

    overrides = list(set_) + ([] if detection_rate is None else [f"background.detection_rate={detection_rate}"])
    settings = load_track_config(config, overrides)
    # The mask cache's default place follows the sequence root given here.
    settings = settings.model_copy(update={"sequence": settings.sequence.model_copy(update={"root": root})})
    names = None if cameras is None else [c.strip() for c in cameras.split(",") if c.strip()]
    sequence = open_sequence(root, subject, action, trial, cameras=names)
    wanted = _frame_numbers(frames, sequence.frames)
    atomic.make_folder(out, source=f"--out ({out})")
    written = write_mask_files(open_masks(sequence, settings, undistort=undistort), out, wanted, png=png)
    typer.echo(f"wrote {len(wanted)} frame(s) x {len(sequence.cameras)} camera(s) of masks to {out} ({written} files)")
