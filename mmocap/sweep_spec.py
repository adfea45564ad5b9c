"""Sweep files: a grid of tracking runs (sequence × vertices × evaluations × strategy × seed ×
arms), read, validated and expanded into named runs before anything runs.

A sweep file is YAML with three keys::

    base_config: default.yaml          # optional: a track config, relative to this file
    base: {sequence: {short: true}}    # optional: track-config sections merged over base_config
    grid:                              # dotted track-config keys -> lists of values
      sequence.name: [S1_Walking, S2_Walking]
      tracker.evaluations: [500, 1500]
    output: results/sweeps/example     # the sweep folder (relative to the working directory)

Settings that differ in several keys at once (a method against another) are **arms**, named sets
of dotted keys, crossed with the rest of the grid by the grid key ``arm``::

    arms:
      paper: {tracker.optimizer: cmaes, tracker.prediction: 0.0}
      default: {}                      # the base as it is
    grid:
      arm: [paper, default]

Every grid point is validated before anything runs and becomes one run folder
``<output>/runs/<name>`` whose name spells out the point (``S1_Walking__ev500__v27393__s0__threads-simd``).
:mod:`mmocap.sweep` runs them; ``<output>/sweep.json`` records the spec
(:meth:`Sweep.record`) and :data:`SWEEP_FORMAT`.
"""

from __future__ import annotations

import itertools
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError, field_validator

from mmocap import atomic
from mmocap.config import TrackConfig, config_error, config_to_dict, located_errors, parse_track_config, set_dotted
from mmocap.config_input import plain_value_problem, read_yaml
from mmocap.errors import MmocapError

SWEEP_FORMAT = 1
MAX_RUNS = 10_000
"""Most runs one sweep file may hold; its grid is counted before any point is built (a grid of a
million points took minutes and gigabytes to expand): split a larger one into several files."""
CONFIRM_RUNS = 1_000
"""``mmocap sweep`` asks before running more runs than this (``--yes`` runs them without asking)."""

DESCRIBED_KEYS = frozenset({
    "sequence.name", "sequence.short", "sequence.subject", "sequence.action", "sequence.trial",
    "body.vertices", "tracker.evaluations", "tracker.strategy", "tracker.seed",
})
"""Grid keys that the standard columns already tell apart; every other grid key gets a runs.csv column
of its own (named by the dotted key, after the standard columns), so that rows stay distinguishable."""

# Short spellings of the usual grid axes in run-folder names; other keys are spelled key-value.
_NAME_PARTS = (
    ("tracker.evaluations", "ev{}"),
    ("body.vertices", "v{}"),
    ("tracker.seed", "s{}"),
    ("tracker.strategy", "{}"),
)


ARM_KEY = "arm"
"""The grid key whose values are the names of the sweep file's ``arms``."""


class _SweepFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    base_config: Path | None = None
    base: dict[str, Any] = {}
    arms: dict[str, dict[str, Any]] = {}
    grid: dict[str, list[Any]]
    output: Path

    @field_validator("base_config", "output", mode="before")
    @classmethod
    def _path(cls, value, info):
        # the rules of every config path: no date, no control character, not empty (the current folder)
        problem = plain_value_problem(value, cls.model_fields[info.field_name].annotation)
        if problem:
            raise ValueError(problem)
        return value


@dataclass(frozen=True)
class SweepRun:
    """One grid point: its position in grid order, folder name, grid values and resolved config."""

    index: int
    name: str
    values: dict[str, Any]
    config: TrackConfig


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: where it came from, its folder, its base config (the base with the
    grid's first values, so that it is whole when the grid gives what the base lacks) and its runs
    in grid order."""

    source: Path
    folder: Path
    base: TrackConfig
    grid: dict[str, list[Any]]
    runs: tuple[SweepRun, ...]
    arms: dict[str, dict[str, Any]]

    def record(self) -> dict[str, Any]:
        """What ``sweep.json`` holds: the format, the spec and the resolved base config (without
        the output and the keys that the grid or the arms give)."""
        base = config_to_dict(self.base)
        base.pop("output")
        for key in varied_keys(self.grid, self.arms):
            pop_dotted(base, key)
        record = {"format": SWEEP_FORMAT, "source": str(self.source), "base": base, "grid": self.grid, "runs": len(self.runs)}
        return dict(record, arms=self.arms) if self.arms else record


# -- the spec ---------------------------------------------------------------------------------------


def merge_sections(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` merged into ``base`` section by section (a new dict)."""
    result = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(result.get(key), dict):
            result[key] = merge_sections(result[key], value)
        else:
            result[key] = value
    return result


def pop_dotted(data: dict[str, Any], key: str) -> None:
    """Remove the dotted ``key`` from a nested dict, if it is there."""
    head, _, rest = key.partition(".")
    if rest and isinstance(data.get(head), dict):
        pop_dotted(data[head], rest)
    elif not rest:
        data.pop(head, None)


def varied_keys(grid: dict[str, Any], arms: dict[str, dict[str, Any]]) -> set[str]:
    """The dotted keys that the grid and its arms give."""
    return (set(grid) - {ARM_KEY}) | {key for settings in arms.values() for key in settings}


def _check_arms(spec: _SweepFile, path: Path) -> None:
    """MmocapError unless the arms and the grid's ``arm`` key name each other and every arm's keys are config keys."""
    if ARM_KEY in spec.grid and not spec.arms:
        raise MmocapError(f"grid: {ARM_KEY}: names arms, but the sweep file has no arms", source=path)
    if spec.arms and ARM_KEY not in spec.grid:
        raise MmocapError(f"arms: given, but the grid has no {ARM_KEY} key to cross them with the grid", source=path)
    for name, settings in spec.arms.items():
        if not re.fullmatch(r"[A-Za-z0-9_-]+", name):
            raise MmocapError(f"arms: {name!r}: an arm name is letters, digits, _ and - (it names run folders)", source=path)
        for key in settings:
            if key in spec.grid:
                raise MmocapError(f"arms: {name}: {key}: the grid gives this key too", source=path)
            _check_grid_key(key, path, where=f"arms: {name}")
    for value in spec.grid.get(ARM_KEY, []):
        if value not in spec.arms:
            raise MmocapError(f"grid: {ARM_KEY}: unknown arm {value!r}; the sweep's arms are {', '.join(spec.arms)}", source=path)


def _covers(grid_key: str, key: str) -> bool:
    """Whether an error at the dotted ``key`` is about a value the grid key gives."""
    return key == grid_key or key.startswith(grid_key + ".") or grid_key.startswith(key + ".")


def _check_grid_key(key: str, source: Path, where: str = "grid") -> None:
    """MmocapError unless ``key`` is ``section.field`` (or deeper) of a track config, other than the
    output; the message starts with ``where`` (the grid, or an arm)."""
    parts = key.split(".")
    section = TrackConfig.model_fields.get(parts[0])
    if len(parts) < 2 or section is None or parts[1] not in section.annotation.model_fields:
        raise MmocapError(f"{where}: {key}: no such config key (keys are section.key, e.g. tracker.evaluations)",
                          source=source)
    if parts[0] == "output":
        raise MmocapError(f"{where}: {key}: the sweep sets each run's output folder; set the sweep's output instead",
                          source=source)


def _value_text(value: Any) -> str:
    text = json.dumps(value) if isinstance(value, (list, dict)) else str(value)
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-") or "x"


def run_name(config: TrackConfig, values: dict[str, Any]) -> str:
    """The run folder name of a grid point: the sequence label, evaluations, vertices, seed and
    strategy (always, so that a folder name says what ran), then any other grid key as key-value."""
    parts = [config.sequence.label] + [pattern.format(_value_text(_get_dotted(config, key))) for key, pattern in _NAME_PARTS]
    named = {"sequence.name", "sequence.short", *(key for key, _ in _NAME_PARTS)}
    parts += [f"{key.rsplit('.', 1)[-1]}-{_value_text(value)}" for key, value in values.items() if key not in named]
    return "__".join(parts)


def _get_dotted(config: TrackConfig, key: str) -> Any:
    value: Any = config
    for part in key.split("."):
        value = getattr(value, part)
    return value


def _resolved(path: Path, source: str) -> Path:
    """``path`` made absolute, links followed; MmocapError naming ``source`` for a link loop."""
    try:
        return path.resolve()
    except (RuntimeError, OSError) as error:  # Python < 3.13 raises RuntimeError on a loop
        raise MmocapError(f"{path} cannot be followed: {error}", source=source) from None


def _absolute(config: TrackConfig, folder: Path, source: str) -> TrackConfig:
    """The config with its run folder set and its sequence root made absolute (workers elsewhere)."""
    sequence = config.sequence.model_copy(update={"root": _resolved(config.sequence.root, f"{source}: sequence.root")})
    output = config.output.model_copy(update={"folder": folder.resolve()})
    return config.model_copy(update={"sequence": sequence, "output": output})


def load_sweep(path: str | Path, output: str | Path | None = None) -> Sweep:
    """Read and validate a sweep file, expanding its grid into runs.

    Parameters
    ----------
    path : path
        The sweep YAML (``base_config``, ``base``, ``grid``, ``output``).
    output : path, optional
        Replaces the file's ``output`` (the sweep folder).

    Returns
    -------
    Sweep
        Every grid point validated as a :class:`TrackConfig`, in grid order (the last grid key
        varies fastest).

    Raises
    ------
    MmocapError
        Naming the sweep file and the key at fault: an unknown grid key, an empty grid or list,
        more than :data:`MAX_RUNS` grid points (counted before any is built), a grid point that
        is not a valid track config, two points with the same folder name.
    """
    path = Path(path)
    data = read_yaml(path)
    if output is not None:
        data["output"] = str(output)
    try:
        spec = _SweepFile.model_validate(data)
    except ValidationError as error:
        raise config_error(located_errors(error), path) from None
    base_data: dict[str, Any] = {}
    if spec.base_config is not None:
        base_path = spec.base_config if spec.base_config.is_absolute() else path.parent / spec.base_config
        base_data = read_yaml(base_path)
    base_data = merge_sections(base_data, spec.base)
    folder = _resolved(atomic.check_folder(spec.output, source=f"{path}: output"), f"{path}: output")
    if not spec.grid:
        raise MmocapError("grid: is empty; give at least one key with a list of values", source=path)
    for key, values in spec.grid.items():
        if key != ARM_KEY:
            _check_grid_key(key, path)
        if not values:
            raise MmocapError(f"grid: {key}: the list of values is empty", source=path)
    count = grid_size(spec.grid)
    if count > MAX_RUNS:
        sizes = " x ".join(f"{key} {len(values)}" for key, values in spec.grid.items())
        raise MmocapError(f"grid: {count:,} runs ({sizes}), more than the {MAX_RUNS:,} one sweep may hold; split it into "
                          "several sweep files", source=path)
    _check_arms(spec, path)
    varied = varied_keys(spec.grid, spec.arms)
    # The base alone need not be a whole config: the grid may give what it lacks (a subject).
    try:
        TrackConfig.model_validate(base_data)
    except ValidationError as error:
        errors = [(key, message) for key, message in located_errors(error) if not any(_covers(g, key) for g in varied)]
        if errors:
            raise config_error(errors, f"{path} (base)") from None
    runs: list[SweepRun] = []
    names: dict[str, int] = {}
    for index, point in enumerate(itertools.product(*spec.grid.values())):
        values = dict(zip(spec.grid, point))
        point_data = base_data
        for key, value in values.items():
            settings = spec.arms[value].items() if key == ARM_KEY else [(key, value)]
            for dotted, setting in settings:
                point_data = set_dotted(point_data, dotted, setting)
        described = ", ".join(f"{key}={value}" for key, value in values.items())
        config = parse_track_config(point_data, f"{path}: grid point {index + 1} ({described})")
        name = run_name(config, values)
        if name in names:
            raise MmocapError(f"grid points {names[name] + 1} and {index + 1} get the same run folder {name!r}", source=path)
        if Path(name).name != name or name in (".", ".."):  # run_name keeps to [A-Za-z0-9._-]; this guarantees it
            raise MmocapError(f"grid point {index + 1} ({described}): its run folder {name!r} is not inside runs/", source=path)
        names[name] = index
        runs.append(SweepRun(index, name, values, _absolute(config, folder / "runs" / name, str(path))))
    # absolute like the runs' configs, so that sweep.json tells apart a resume from another directory
    base = runs[0].config
    return Sweep(path, folder, base, dict(spec.grid), tuple(runs), dict(spec.arms))


def grid_size(grid: dict[str, list[Any]]) -> int:
    """The number of runs of a grid (the product of its lists' lengths), counted without building them."""
    return math.prod(len(values) for values in grid.values())


def extra_columns(sweep: Sweep) -> tuple[str, ...]:
    """The grid keys that get a runs.csv column of their own (see :data:`DESCRIBED_KEYS`)."""
    return tuple(key for key in sweep.grid if key not in DESCRIBED_KEYS)
