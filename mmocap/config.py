"""Validated experiment configs (pydantic, unknown keys rejected). Defaults live only here.

A track config is a YAML file with the sections below; any key can be overridden from the
command line as ``section.key=value`` (the value is parsed as YAML). Errors name the file and
the dotted key, e.g. ``configs/x.yaml: tracker.evaluations: must be > 0``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from mmocap.errors import MmocapError

BUILTIN_SEQUENCES = ("S1_Walking", "S1_Gestures", "S2_Walking", "S2_Gestures", "S3_Walking", "S3_Gestures")
VERTEX_PRESETS = {"27k": 27393, "20k": 20544, "13k": 13695}
DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "configs" / "default.yaml"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SequenceConfig(_Strict):
    """Which recording to track."""

    source: Literal["synthetic", "humaneva"] = "synthetic"
    name: str = Field("S1_Walking", description="built-in synthetic sequence (synthetic source)")
    root: Path = Field(Path("data/sequences"), description="where synthetic sequences are generated, or the HumanEva-I root")
    subject: str | None = Field(None, description="HumanEva-I subject, e.g. S1 (humaneva source)")
    action: str | None = Field(None, description="HumanEva-I action, e.g. Walking (humaneva source)")
    trial: int = Field(1, ge=1)
    short: bool = Field(False, description="the ~30-frame variant of a synthetic sequence")
    cameras: list[str] | None = Field(None, description="camera names to use; all when omitted")
    first_frame: int | None = Field(None, ge=1, description="first video frame to track (HumanEva numbering)")
    last_frame: int | None = Field(None, ge=1, description="last video frame to track, inclusive")

    @model_validator(mode="after")
    def _check(self):
        if self.source == "synthetic" and self.name not in BUILTIN_SEQUENCES:
            raise ValueError(f"name: unknown synthetic sequence {self.name!r}; built-ins are {', '.join(BUILTIN_SEQUENCES)}")
        if self.source == "humaneva" and (self.subject is None or self.action is None):
            raise ValueError("subject and action are required for a humaneva sequence")
        if self.first_frame and self.last_frame and self.last_frame < self.first_frame:
            raise ValueError(f"last_frame ({self.last_frame}) is before first_frame ({self.first_frame})")
        if self.cameras is not None and len(self.cameras) == 0:
            raise ValueError("cameras: give at least one camera, or omit the key for all")
        return self

    @property
    def label(self) -> str:
        """A short name for the sequence, used in output folders and tables."""
        if self.source == "synthetic":
            return self.name + ("_short" if self.short else "")
        return f"{self.subject}_{self.action}_{self.trial}"


class BodyConfig(_Strict):
    """The body model the tracker fits."""

    vertices: int = Field(27393, ge=500, le=200_000, description="vertex count (paper presets 27393, 20544, 13695)")
    measurements: dict[str, float] | None = Field(
        None, description="subject measurements in metres (height, thigh, ...); default: the sequence's, if it has them"
    )
    seed: int = Field(0, description="seed of the surface resampling")

    @field_validator("vertices", mode="before")
    @classmethod
    def _preset(cls, value):
        return VERTEX_PRESETS.get(value, value) if isinstance(value, str) else value


class BackgroundConfig(_Strict):
    """Horprasert background subtraction."""

    detection_rate: float = Field(0.999, gt=0.5, lt=1.0, description="target detection rate that sets the thresholds")
    per_camera: dict[str, dict[str, float]] = Field(default_factory=dict, description="threshold overrides per camera")
    background_frames: int = Field(40, ge=5, description="background frames used to fit the model")
    erode: int = Field(0, ge=0, le=5, description="pixels peeled off each mask's border (the blur halo around the person)")
    grey_shadows: bool = Field(True, description="remove cast shadows from grey cameras' masks by their texture")


class TrackerConfig(_Strict):
    """The optimiser and the fitness strategy."""

    strategy: str = Field("threads-simd", description="fitness strategy (mmocap bench lists them)")
    evaluations: int = Field(1500, gt=0, description="fitness evaluations per frame")
    population: int | None = Field(
        20, ge=2, description="CMA-ES population; null for pycma's default 4 + 3 ln(39) = 14 (docs/tracking.md compares them)"
    )
    sigma_translation: float = Field(0.02, gt=0, description="initial step size of Tx, Ty, Tz (metres)")
    sigma_rotation: float = Field(0.06, gt=0, description="initial step size of the rotations (radians)")
    seed: int = Field(0, description="seed of the search")
    init: Literal["ground-truth", "rest"] = Field(
        "ground-truth", description="first-frame pose: fitted to the first frame's ground-truth joints, or the rest pose"
    )

    @field_validator("strategy")
    @classmethod
    def _strategy(cls, value):
        from mmocap.kernels import STRATEGIES

        if value not in STRATEGIES:
            raise ValueError(f"unknown strategy {value!r}; choose one of {', '.join(STRATEGIES)}")
        return value


class OutputConfig(_Strict):
    """Where the run's files go, and the mask cache."""

    folder: Path = Field(Path("results/track/{sequence}"), description="run folder; {sequence} is replaced by the sequence label")
    # Output keys never change the poses, so the run's config digest and a sweep's base leave them out.
    mask_cache: bool = Field(True, description="keep each sequence's masks in mask_cache_folder, computed once")
    mask_cache_folder: Path | None = Field(
        None, description="the mask cache (shared by runs and sweeps); null: mask-cache/ in sequence.root (set it for a read-only root)"
    )


class TrackConfig(_Strict):
    """Everything ``mmocap track`` needs; saved, resolved, in each run's ``run.json``."""

    sequence: SequenceConfig = SequenceConfig()
    body: BodyConfig = BodyConfig()
    background: BackgroundConfig = BackgroundConfig()
    tracker: TrackerConfig = TrackerConfig()
    output: OutputConfig = OutputConfig()

    @property
    def run_folder(self) -> Path:
        return Path(str(self.output.folder).replace("{sequence}", self.sequence.label))


def _format_error(error: ValidationError) -> str:
    first = error.errors()[0]
    location = ".".join(str(part) for part in first["loc"])
    message = first["msg"].removeprefix("Value error, ")
    if first["type"] == "extra_forbidden":
        message = "unknown key"
    return f"{location}: {message}" if location else message


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping, with MmocapError naming the file if it is missing or malformed."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MmocapError("no such file", source=path) from None
    except (OSError, UnicodeDecodeError) as error:
        raise MmocapError(f"cannot read: {error}", source=path) from None
    except yaml.YAMLError as error:
        raise MmocapError(f"not valid YAML: {str(error).splitlines()[0]}", source=path) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise MmocapError("must be a mapping of config sections", source=path)
    return data


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``section.key=value`` overrides (values parsed as YAML) to a nested dict, returning a new one."""
    result = {key: dict(value) if isinstance(value, dict) else value for key, value in data.items()}
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise MmocapError(f"expected KEY=VALUE, got {item!r}", source="--set")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            raise MmocapError(f"cannot parse the value of {key!r}: {raw!r}", source="--set") from None
        parts = key.strip().split(".")
        node = result
        for part in parts[:-1]:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            elif not isinstance(child, dict):
                raise MmocapError(f"{'.'.join(parts)}: {part} is not a section", source="--set")
            else:
                child = node[part] = dict(child)
            node = child
        node[parts[-1]] = value
    return result


def parse_track_config(data: dict[str, Any], source: str | Path, overrides: list[str] = ()) -> TrackConfig:
    """Validate a nested dict as a :class:`TrackConfig`; MmocapError names the key and its origin:
    the ``--set`` override that gave it, else ``source``."""
    try:
        return TrackConfig.model_validate(data)
    except ValidationError as error:
        message = _format_error(error)
        for item in overrides:
            key = item.partition("=")[0].strip()
            if message.startswith(f"{key}:") or message.startswith(f"{key.split('.')[0]}: {key.split('.', 1)[-1]}:"):
                raise MmocapError(message, source=f"--set {item}") from None
        raise MmocapError(message, source=source) from None


def load_track_config(path: str | Path | None = None, overrides: list[str] = ()) -> TrackConfig:
    """Read a track config (the built-in default when ``path`` is None) and apply overrides."""
    if path is None:
        # configs/default.yaml spells out the model defaults for users to copy; an installed
        # (non-editable) package without the repository falls back to the same defaults.
        path = DEFAULT_CONFIG
        data = read_yaml(path) if path.exists() else {}
    else:
        path = Path(path)
        data = read_yaml(path)
    data = apply_overrides(data, list(overrides))
    return parse_track_config(data, path, list(overrides))


def config_to_dict(config: BaseModel) -> dict[str, Any]:
    """A JSON/YAML-ready dict of a config (paths as strings)."""
    return config.model_dump(mode="json")
