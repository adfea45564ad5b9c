"""Validated experiment configs (pydantic, unknown keys rejected). Defaults live only here.

A track config is a YAML file with the sections below; any key can be overridden from the
command line as ``section.key=value`` (the value is parsed as YAML), and the CLI's shortcuts
(``--evaluations``, ``--out`` ...) set typed values. Every error is reported, on one line that
names where the value came from (the file, the ``--set`` item or the option) and the dotted key,
e.g. ``configs/x.yaml: tracker.evaluations: Input should be greater than 0``. Rules between
fields (evaluations >= population) live in the models, so that a sweep checks them on loading.

Every field of every section keeps the rules of :mod:`mmocap.config_input` (the base class
:class:`_Strict` applies them, so a new key keeps them without a word): a float is finite and
within +-1e6, an integer within +-(2**31 - 1), true/false is no number, a YAML date no text, no
text holds a control character and no path is empty.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from mmocap.background import HIDDEN_NOISE
from mmocap.body import MAX_VERTICES, MIN_VERTICES, VERTEX_PRESETS, Measurements
from mmocap.config_input import check_path_name, load_yaml_text, magnitude_problem, plain_value_problem, read_yaml
from mmocap.datasets import BUILTIN_SEQUENCES
from mmocap.errors import MmocapError
from mmocap.plan import (
    ACTIVE_DOF,
    BUILTIN_HIERARCHIES,
    LOCAL_GENERATIONS,
    default_population,
    hierarchy_capped,
    make_plan,
    restart_evaluations,
)

DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "configs" / "default.yaml"
"""The tracked degrees of freedom (39)."""


class _Strict(BaseModel):
    """The base of every config section: unknown keys rejected, and the rules of every field
    (the module docstring): :func:`plain_value_problem` on the raw value, :func:`magnitude_problem`
    on the validated one, and pydantic's own refusal of infinities and NaN."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _plain_value(cls, value, info):
        problem = plain_value_problem(value, cls.model_fields[info.field_name].annotation)
        if problem:
            raise ValueError(problem)
        return value

    @field_validator("*", mode="after")
    @classmethod
    def _magnitude(cls, value):
        problem = magnitude_problem(value)
        if problem:
            raise ValueError(problem)
        return value


class SequenceConfig(_Strict):
    """Which recording to track."""

    source: Literal["synthetic", "humaneva", "recording"] = Field(
        "synthetic", description="synthetic: a built-in sequence; humaneva: a HumanEva-I-layout trial; recording: a "
        "recording folder (videos/, calibration/, optional pose/ keypoints: docs/recordings.md)"
    )
    name: str = Field("S1_Walking", description="built-in synthetic sequence (synthetic source)")
    root: Path = Field(Path("data/sequences"), description="where synthetic sequences are generated, the HumanEva-I "
                       "root, or the recording folder")
    subject: str | None = Field(None, description="HumanEva-I subject, e.g. S1 (humaneva source)")
    action: str | None = Field(None, description="HumanEva-I action, e.g. Walking (humaneva source)")
    trial: int = Field(1, ge=1)
    short: bool = Field(False, description="the ~30-frame variant of a synthetic sequence")
    cameras: list[str] | None = Field(None, description="camera names to use; all when omitted")
    first_frame: int | None = Field(None, ge=1, description="first video frame to track (HumanEva numbering; a "
                                    "recording's frames count from 1)")
    last_frame: int | None = Field(None, ge=1, description="last video frame to track, inclusive")
    image_scale: float | None = Field(None, gt=0, le=4, description="working resolution: cameras, images, masks and "
                                      "patch sides at this factor of the videos' size (e.g. 0.25); null: 1 for synthetic and "
                                      "humaneva sequences, and for recordings the factor that brings the largest image's "
                                      "longest side to 480 pixels")
    calibration: Path | None = Field(None, description="recording: the calibration file, when its calibration/ folder "
                                     "holds more than one")
    keypoints: bool = Field(True, description="recording: use its 2-D keypoints (pose/<camera>_json/) when it has them")
    take: str | None = Field(None, description="recording: the take of an anipose session whose videos-raw/ holds "
                             "several (<take>-cam<X>.<ext>)")
    subject_mismatch: float = Field(0.0, ge=0, le=2, description="synthetic: a subject that is not the tracker's "
                                    "template (other lengths and girth, loose clothes, hair; 1 the typical amount, 0 "
                                    "off); the tracker is told only the height and tape-measured lengths")
    calibration_error_px: float = Field(0.0, ge=0, le=20, description="synthetic: the calibration the tracker reads "
                                        "reprojects the capture volume this many pixels (RMS) from the true cameras; 0 off")

    @model_validator(mode="after")
    def _check(self):
        if self.source == "synthetic" and self.name not in BUILTIN_SEQUENCES:
            raise ValueError(f"name: unknown synthetic sequence {self.name!r}; built-ins are {', '.join(BUILTIN_SEQUENCES)}")
        missing = [key for key in ("subject", "action") if getattr(self, key) is None]
        if self.source == "humaneva" and missing:
            also = f" (and so is {missing[1]})" if len(missing) > 1 else ""
            raise ValueError(f"{missing[0]}: required for a humaneva sequence{also}")
        for key in ("subject", "action"):
            if getattr(self, key) is not None:
                check_path_name(getattr(self, key), key)
        for camera in self.cameras or ():
            check_path_name(camera, "cameras")
        if self.first_frame and self.last_frame and self.last_frame < self.first_frame:
            raise ValueError(f"last_frame ({self.last_frame}) is before first_frame ({self.first_frame})")
        if self.take is not None:
            if self.source != "recording":
                raise ValueError(f"take: a key of recordings (anipose sessions), not of a {self.source} sequence")
            check_path_name(self.take, "take")
        knobs = [key for key in ("subject_mismatch", "calibration_error_px") if getattr(self, key)]
        if knobs and self.source != "synthetic":
            raise ValueError(f"{knobs[0]}: a knob of the synthetic sequences, not of a {self.source} sequence")
        if self.cameras is not None and len(self.cameras) == 0:
            raise ValueError("cameras: give at least one camera, or omit the key for all")
        return self

    @property
    def label(self) -> str:
        """A short name for the sequence, used in output folders and tables."""
        if self.source == "synthetic":
            return self.name + ("_short" if self.short else "")
        if self.source == "recording":
            return (Path(self.root).resolve().name or "recording") + (f"_{self.take}" if self.take else "")
        return f"{self.subject}_{self.action}_{self.trial}"


#: Sequence keys added after runs were published, with the value that means what runs did before
#: them: left out of the poses' digest at that value, so that those runs resume.
SEQUENCE_KEYS_SINCE = {"image_scale": 1.0, "calibration": None, "keypoints": True, "subject_mismatch": 0.0,
                       "calibration_error_px": 0.0, "take": None}


def sequence_relevant(sequence: dict[str, Any]) -> dict[str, Any]:
    """The ``sequence`` section of a config dict without the keys of :data:`SEQUENCE_KEYS_SINCE`
    at their old meaning."""
    return {key: value for key, value in sequence.items()
            if not (key in SEQUENCE_KEYS_SINCE and value == SEQUENCE_KEYS_SINCE[key])}


class BodyConfig(_Strict):
    """The body model the tracker fits."""

    vertices: int = Field(13695, ge=MIN_VERTICES, le=MAX_VERTICES, description="vertex count (paper presets 27393, 20544, "
                          "13695); 13,695 by default since the error-floor study (docs/paper.md)")
    measurements: Measurements | None = Field(
        None, description="subject measurements in metres (height, thigh, ...); default: the sequence's, if it has them"
    )
    seed: int = Field(0, ge=0, description="seed of the surface resampling")
    arm_lengths: Literal["silhouettes", "height"] = Field(
        "silhouettes", description="a refined run (background.refine_passes) whose subject's upper arms and forearms "
        "nothing gives (keypoints, a static trial, body.measurements): silhouettes (the default) measures them from "
        "the previous pass's silhouettes; height keeps the template's, scaled to the height (docs/recordings.md)")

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
    refine_passes: int | Literal["auto"] = Field(
        "auto", description="plate-free backgrounds: track, fit the background again with the tracked body as the "
        "person prior, and track again, this many times, 0 to 3 (each costs a pass); auto (the default): once for a "
        "recording tracked without keypoints, never otherwise (docs/recordings.md)")
    hull_prior: bool = Field(
        False, description="plate-free backgrounds without keypoints: narrow the standing cylinder to the visual hull "
        "of its masks, as each camera sees it (docs/recordings.md)")
    core_prior: bool = Field(
        True, description="plate-free backgrounds without keypoints: leave out of the background a narrow standing core "
        "at the subject's place, what moves around it and the visual hull of the cylinder's masks, instead of the whole "
        "standing cylinder (docs/recordings.md)")
    floor_transfer: bool = Field(
        True, description="plate-free backgrounds: where a pixel no sampled frame uncovers sees the floor, take its "
        "background from the other cameras that see that floor point alike, instead of filling it in from around it "
        "(docs/recordings.md)")
    hidden_noise: float | Literal["measured", "auto"] = Field(
        "auto", description="plate-free backgrounds: the noise of the pixels no sampled frame uncovers (their "
        "background filled in from around them), in multiples of the others'; lower finds more of a person who stays in "
        "place and more false foreground where the fill is wrong; measured: from each camera's fill error; auto (the "
        f"default): measured, at most {HIDDEN_NOISE}, the fixed multiple before it (docs/recordings.md)")

    @field_validator("refine_passes", mode="before")
    @classmethod
    def _refine_passes(cls, value):
        if value == "auto":
            return value
        if isinstance(value, bool):  # as every other count says it
            raise ValueError(f"expects a number, got {str(value).lower()} (a true/false value)")
        if not isinstance(value, int) or not 0 <= value <= 3:
            raise ValueError(f"must be 0, 1, 2, 3 or auto; got {value!r}")
        return value

    @field_validator("hidden_noise", mode="before")
    @classmethod
    def _hidden_noise(cls, value):
        if value in ("measured", "auto"):
            return value
        if isinstance(value, bool) or not isinstance(value, int | float) or not 1.0 <= value <= 20.0:
            raise ValueError(f"must be a number from 1 to 20, measured or auto; got {value!r}")
        return float(value)

    @field_validator("per_camera")
    @classmethod
    def _thresholds(cls, value):
        # Which thresholds a camera takes (colour or grey) is checked once its sequence is open.
        if not value:
            return value  # without importing cv2
        from mmocap.background import COLOR_THRESHOLDS

        for camera, overrides in value.items():
            for key in overrides:
                if key not in COLOR_THRESHOLDS:
                    raise ValueError(f"{camera}.{key}: unknown threshold; choose from {', '.join(COLOR_THRESHOLDS)}")
        return value


class StageConfig(_Strict):
    """One stage of a hierarchical search (``tracker.hierarchy`` as a list)."""

    joints: list[str] = Field(description="joints whose free parameters the stage searches; their descendants move with them")
    share: float | None = Field(
        None, gt=0, le=1, description="share of each pass's budget; null for all stages: by free parameters"
    )
    sigma_scale: float = Field(1.0, gt=0, description="factor on the initial step sizes")
    population: int | None = Field(
        None, ge=2, description="the stage's population; null: tracker.stage_population (pycma's default for the stage's "
        "dimension when that is null too)"
    )


class PsoConfig(_Strict):
    """``tracker.optimizer: pso``: constriction PSO, global best (Clerc & Kennedy 2002)."""

    chi: float = Field(0.7298, gt=0, le=1, description="constriction factor")
    c1: float = Field(2.05, ge=0, description="cognitive coefficient (pull to a particle's own best)")
    c2: float = Field(2.05, ge=0, description="social coefficient (pull to the swarm's best)")
    velocity: float = Field(2.0, gt=0, description="velocity limit per coordinate, in its initial step sizes")


class DeConfig(_Strict):
    """``tracker.optimizer: de``: DE/rand/1/bin (Storn & Price 1997)."""

    f: float = Field(0.5, gt=0, le=2, description="differential weight F")
    cr: float = Field(0.9, ge=0, le=1, description="crossover probability CR")


class ApfConfig(_Strict):
    """``tracker.optimizer: apf``: the annealed particle filter (Deutscher & Reid 2005)."""

    layers: int = Field(10, ge=1, le=100, description="annealing layers (fewer where a stage's budget holds fewer populations)")
    survival: float = Field(0.5, gt=0, lt=1, description="survival rate alpha of a layer; the diffusion shrinks by it per layer")


LEAN_CMAES_MIN_POPULATION = 6
"""pycma mirrors samples below this population (its ``CMA_mirrors: popsize < 6``), which the
NumPy sep-CMA-ES loop (``tracker.cmaes.implementation: numpy``) does not reproduce."""


class CmaesConfig(_Strict):
    """``tracker.optimizer: cmaes``: pycma's CMA-ES (Hansen & Ostermeier 2001) and two of its variants,
    run by pycma's own loop or, for sep-CMA-ES, by the same update in NumPy."""

    covariance: Literal["full", "diagonal"] = Field(
        "full", description="full: pycma's default; diagonal: sep-CMA-ES (Ros & Hansen 2008, pycma's CMA_diagonal), a "
        "diagonal covariance learnt with a larger rate, cheaper a generation (docs/tracking.md)"
    )
    active: bool | None = Field(
        None, description="active CMA (pycma's CMA_active: negative weights for the worst candidates); null: on in the "
        "flat search (pycma's default), off in the hierarchical search's stages"
    )
    implementation: Literal["pycma", "numpy"] = Field(
        "pycma", description="pycma: pycma's own ask/tell loop; numpy (covariance: diagonal only): pycma's sep-CMA-ES "
        "update with pycma's constants in a lean NumPy loop, the same candidates to the last bit, a fraction of "
        "pycma's time (docs/tracking.md)"
    )

    def active_in(self, search: str) -> bool:
        """Whether active CMA runs in ``search``: ``active``, or when null, on in the flat search
        (pycma's default) and off in the hierarchical stages (its negative update can make a small
        stage's variance negative, which pycma rejects)."""
        return self.active if self.active is not None else search == "flat"

    def pycma_options(self, search: str) -> dict[str, bool]:
        """pycma's own options for this section in ``search`` (``flat`` or ``hierarchical``); none
        for pycma's defaults."""
        options = {}
        if not self.active_in(search):
            options["CMA_active"] = False
        if self.covariance == "diagonal":
            options["CMA_diagonal"] = True
        return options


OPTIMIZER_OPTIONS = {"cmaes": CmaesConfig, "pso": PsoConfig, "de": DeConfig, "apf": ApfConfig}
"""The optimisers with options, each under ``tracker.<name>``."""

ABSENT_MEANT = {"body": {"arm_lengths": "height"}, "tracker": {"prediction": 0.0, "previous_pass": False},
                "background": {"hidden_noise": HIDDEN_NOISE, "refine_passes": 0, "floor_transfer": False,
                               "core_prior": False}}
"""Keys added to the config whose absence from a record written before them means another value
than their default: every run then started at the previous frame's pose, filled a plate-free
background's hidden pixels from around them with a fixed tolerance, left the whole standing
cylinder out of a keypoint-free one, refined no background, measured no arm and tried no previous
pass's pose."""


def record_config(data: dict[str, Any]) -> dict[str, Any]:
    """A config dict read from a record (``run.json``) with the keys it predates at what their
    absence meant (:data:`ABSENT_MEANT`), not at today's defaults."""
    data = dict(data)
    for section, keys in ABSENT_MEANT.items():
        values = dict(data.get(section) or {})
        for key, value in keys.items():
            values.setdefault(key, value)
        data[section] = values
    return data


def pose_relevant(data: dict[str, Any]) -> dict[str, Any]:
    """A config dict (:func:`config_to_dict`) without what cannot change the poses: the options of
    the optimisers ``tracker.optimizer`` does not name, the key itself when it is the default
    CMA-ES, ``tracker.cmaes`` when it asks for what the search does without it (its
    ``implementation`` always: both send the same candidates),
    ``tracker.hierarchy_evaluations`` where it splits no budget, ``tracker.prediction`` at 0,
    ``tracker.previous_pass`` off or outside a refined recording,
    ``background.refine_passes`` at 0 or at ``auto`` outside a recording,
    ``background.floor_transfer`` and ``background.core_prior`` off or outside a recording, and
    ``background.hidden_noise`` at the fixed tolerance or outside a recording, so that the digests
    of those runs are those from before the keys existed."""
    tracker = dict(data.get("tracker") or {})
    for name in OPTIMIZER_OPTIONS:
        if tracker.get("optimizer") != name:
            tracker.pop(name, None)
    if tracker.get("optimizer") == "cmaes":
        tracker.pop("optimizer")
        # The section came after the runs of pycma's defaults; an ``active`` that says what the
        # search does anyway (on when flat, off in the stages) leaves the poses as they were.
        cmaes = CmaesConfig.model_validate(tracker.get("cmaes") or {})
        if cmaes.active == CmaesConfig().active_in(tracker.get("search", "flat")):
            cmaes = cmaes.model_copy(update={"active": None})
        # Both implementations send the same candidates (tests/test_search_sep_cmaes.py).
        cmaes = cmaes.model_copy(update={"implementation": CmaesConfig().implementation})
        if cmaes == CmaesConfig():
            tracker.pop("cmaes", None)
        else:
            tracker["cmaes"] = cmaes.model_dump(exclude={"implementation"})
    if tracker.get("prediction") == 0:
        tracker.pop("prediction")
    if tracker.get("keypoint_weight") is None:  # the key came after runs without keypoints
        tracker.pop("keypoint_weight", None)
    if not tracker.get("limb_restarts"):  # the key came after the published runs, which restarted no limb
        tracker.pop("limb_restarts", None)
    # The hierarchy's cap changes a run only where it splits the budget of a hierarchical search;
    # elsewhere the runs are those from before the cap (an absent key meaning its default).
    if "hierarchy_evaluations" in tracker:
        evaluations = tracker.get("evaluations", TrackerConfig.model_fields["evaluations"].default)
        capped = hierarchy_capped(evaluations, tracker["hierarchy_evaluations"])
        if tracker.get("search", "flat") == "flat" or not capped:
            tracker.pop("hierarchy_evaluations")
    background = dict(data.get("background") or {})
    for key in ("refine_passes", "hull_prior", "floor_transfer", "core_prior"):  # keys that came after the published runs, off
        if key in background and not background[key]:
            background.pop(key)
    recording = (data.get("sequence") or {}).get("source") == "recording"
    # Only a recording has a plate-free background to refine: elsewhere auto is no refinement.
    if background.get("refine_passes") == "auto" and not recording:
        background.pop("refine_passes")
    if not recording:  # only a recording's background is plate-free: elsewhere nothing is transferred
        background.pop("floor_transfer", None)
        background.pop("core_prior", None)
    # The fill's tolerance matters only to a recording's plate-free background: a record without
    # the key was made with the fixed one.
    if background.get("hidden_noise") == HIDDEN_NOISE or not recording:
        background.pop("hidden_noise", None)
    body = dict(data.get("body") or {})
    # Arms are measured only between a recording's passes: elsewhere, or kept at the height's, the
    # runs are those from before the key.
    if body.get("arm_lengths") == "height" or not recording or background.get("refine_passes", 0) == 0:
        body.pop("arm_lengths", None)
    # The previous pass's pose is tried only in a refined pass: elsewhere, or off, the runs are
    # those from before the key.
    if not tracker.get("previous_pass") or not recording or background.get("refine_passes", 0) == 0:
        tracker.pop("previous_pass", None)
    return dict(data, body=body, tracker=tracker, background=background,
                sequence=sequence_relevant(dict(data.get("sequence") or {})))


class TrackerConfig(_Strict):
    """The optimiser and the fitness strategy."""

    strategy: str = Field("threads-simd", description="fitness strategy (mmocap bench lists them)")
    evaluations: int = Field(1500, gt=0, description="fitness evaluations per frame")
    population: int | None = Field(
        20, ge=2, description="population (APF: least particles per layer) of the flat search and of the hierarchical "
        "search's full-body refinement; null for pycma's default 4 + 3 ln(39) = 14 (docs/tracking.md compares them)"
    )
    search: Literal["flat", "hierarchical"] = Field("flat", description="flat: one search over all 39 parameters; "
                                                     "hierarchical: the body part by part (docs/tracking.md)")
    optimizer: Literal["cmaes", "pso", "de", "apf"] = Field(
        "pso", description="optimiser of either search: pso (constriction PSO), cmaes (pycma, the paper's), de or apf, "
        "with options under tracker.cmaes, tracker.pso, tracker.de, tracker.apf (docs/tracking.md)"
    )
    cmaes: CmaesConfig = CmaesConfig()
    pso: PsoConfig = PsoConfig()
    de: DeConfig = DeConfig()
    apf: ApfConfig = ApfConfig()
    hierarchy: str | tuple[StageConfig, ...] = Field(
        "6-step", description="hierarchical search: 6-step, 12-step, or a list of stages {joints, share, sigma_scale, population}"
    )
    stage_population: int | None = Field(
        20, ge=2, description="hierarchical search: population of stages that give none, cut to a small stage's "
        "budget (not below 2); null: pycma's default for each stage's dimension (docs/tracking.md)"
    )
    passes: int = Field(1, ge=1, le=10, description="hierarchical search: times the hierarchy is run per frame")
    refine: float = Field(0.0, ge=0, lt=1, description="hierarchical search: budget share of a last full-body stage")
    hierarchy_evaluations: int | None = Field(
        1500, gt=0, description="hierarchical search: most evaluations per frame for the hierarchy's stages; the rest of "
        "tracker.evaluations goes to a last full-body stage (null: no cap; docs/tracking.md)"
    )
    prediction: float = Field(
        1.0, ge=0, le=1, description="share of the root's last move (Tx, Ty, Tz from the frame before the previous to "
        "the previous) added to the next frame's start; 0: start at the previous pose (docs/tracking.md)"
    )
    limb_restarts: int = Field(
        0, ge=0, le=200, description="draws per limb of the limb restarts after each frame's search (each limb's shoulder "
        "and elbow, hip and knee drawn within their joint limits, the best searched locally, kept where it fits better), "
        "their 8 x this many evaluations taken from tracker.evaluations; 0: none (docs/recordings.md)"
    )
    previous_pass: bool = Field(
        True, description="in a refined pass (background.refine_passes), after each frame's search, try the previous "
        "pass's pose of the frame, whole and limb by limb, and keep what fits better both the refined masks and that "
        "pass's own (11 evaluations a frame, taken from tracker.evaluations); false: the search alone "
        "(docs/recordings.md)"
    )
    sigma_translation: float = Field(0.02, gt=0, description="initial step size of Tx, Ty, Tz (metres)")
    sigma_rotation: float = Field(0.06, gt=0, description="initial step size of the rotations (radians)")
    seed: int = Field(0, description="seed of the search")
    keypoint_weight: float | None = Field(
        None, ge=0, le=10, description="weight of the 2-D keypoint term added to the silhouette fitness when the "
        "recording has keypoints (0: silhouettes only); null: 0.3 with keypoints, 0 without (docs/recordings.md)"
    )
    init: Literal["auto", "ground-truth", "rest"] | None = Field(
        None, description="first-frame pose: auto (fitted to the triangulated 2-D keypoints, or found from the "
        "silhouettes), ground-truth (fitted to the first frame's ground-truth joints) or rest; null: ground-truth for "
        "synthetic and humaneva sequences, auto for recordings"
    )

    @field_validator("strategy")
    @classmethod
    def _strategy(cls, value):
        from mmocap.kernels import STRATEGIES

        if value not in STRATEGIES:
            raise ValueError(f"unknown strategy {value!r}; choose one of {', '.join(STRATEGIES)}")
        return value

    @field_validator("hierarchy", mode="before")
    @classmethod
    def _hierarchy(cls, value):
        # Stages are checked one by one so that an error names the stage, not pydantic's union.
        if isinstance(value, str) or value is None:
            return value
        if not isinstance(value, list | tuple):
            raise ValueError("must be 6-step, 12-step or a list of stages")
        stages = []
        for number, item in enumerate(value, start=1):
            try:
                stages.append(StageConfig.model_validate(item))
            except ValidationError as error:
                details = "; ".join(f"{key}: {message}" if key else message for key, message in located_errors(error))
                raise ValueError(f"stage {number}: {details}") from None
        return tuple(stages)

    def flat_population(self, free: int = ACTIVE_DOF) -> int:
        """The flat search's population over ``free`` searched parameters: ``population``, or
        pycma's default for them (:func:`default_population`) when null."""
        return default_population(free) if self.population is None else self.population

    def stages(self) -> tuple[StageConfig, ...]:
        """The stages of ``hierarchy``: a built-in hierarchy's (each with the stage defaults), or the
        stages given; MmocapError naming ``tracker.hierarchy`` for an unknown name."""
        if not isinstance(self.hierarchy, str):
            return tuple(self.hierarchy)
        if self.hierarchy not in BUILTIN_HIERARCHIES:
            raise MmocapError(f"unknown hierarchy {self.hierarchy!r}; built-ins are {', '.join(BUILTIN_HIERARCHIES)}, or "
                              "give a list of stages", source="tracker.hierarchy")
        return tuple(StageConfig(joints=list(joints)) for joints in BUILTIN_HIERARCHIES[self.hierarchy])

    @model_validator(mode="after")
    def _budget_and_seed(self):
        if self.seed < 0:
            raise ValueError(f"seed: must be >= 0, got {self.seed}")
        if self.search == "flat":
            population = self.flat_population()
        else:
            population = self.stage_population or 2
        if self.evaluations < population:
            raise ValueError(f"evaluations: must be at least the population ({population}), got {self.evaluations}")
        samples = self.limb_restarts
        restarts = restart_evaluations(samples)
        if restarts and self.evaluations - restarts < population:
            raise ValueError(f"limb_restarts: {samples} draws per limb spend {restarts} of the "
                             f"{self.evaluations} evaluations, leaving the search fewer than its population ({population})")
        if samples and samples < LOCAL_GENERATIONS:
            raise ValueError(f"limb_restarts: give at least {LOCAL_GENERATIONS} draws per limb, or 0, got {samples}")
        if self.search == "hierarchical" and self.optimizer == "cmaes" and self.cmaes.active:
            # Its negative update can drive a variance below zero in a small stage whose
            # candidates tie (a 3-D neck stage), and pycma then stops the run with an error.
            raise ValueError("cmaes.active: active CMA is not available in the hierarchical search's stages; "
                             "leave it null or false")
        lean = self.optimizer == "cmaes" and self.cmaes.implementation == "numpy"
        if lean and self.cmaes.covariance != "diagonal":
            raise ValueError("cmaes.implementation: numpy runs sep-CMA-ES only; set tracker.cmaes.covariance: diagonal "
                             "or leave the implementation pycma")
        populations = [population]
        if self.search == "hierarchical":
            try:
                populations = [stage.population for stage in make_plan(self)]
            except MmocapError as error:
                message = str(error).removeprefix(f"{error.source}: ")
                key = (error.source or "").removeprefix("tracker.")
                raise ValueError(f"{key}: {message}" if key else message) from None
        if lean and min(populations) < LEAN_CMAES_MIN_POPULATION:
            raise ValueError(f"cmaes.implementation: numpy needs populations of at least {LEAN_CMAES_MIN_POPULATION} "
                             "(pycma mirrors the samples of smaller ones, which the numpy loop does not); this search "
                             f"has one of {min(populations)}: raise the population or leave the implementation pycma")
        return self


class OutputConfig(_Strict):
    """Where the run's files go, and the mask cache."""

    folder: Path = Field(Path("results/track/{sequence}"), description="run folder; {sequence} is replaced by the sequence label")
    # Output keys never change the poses, so the run's config digest and a sweep's base leave them out.
    mask_cache: bool = Field(True, description="keep each sequence's masks in mask_cache_folder, computed once")
    mask_cache_folder: Path | None = Field(
        None,
        description="the mask cache, shared by runs and sweeps; null: mask-cache/ in sequence.root (set it for a read-only root)",
    )


class TrackConfig(_Strict):
    """Everything ``mmocap track`` needs; saved, resolved, in each run's ``run.json``."""

    sequence: SequenceConfig = SequenceConfig()
    body: BodyConfig = BodyConfig()
    background: BackgroundConfig = BackgroundConfig()
    tracker: TrackerConfig = TrackerConfig()
    output: OutputConfig = OutputConfig()

    @model_validator(mode="after")
    def _resolve_defaults(self):
        # The first pose's and the working resolution's defaults depend on the source: resolved
        # here, so that run.json records them.
        # Frozen models: each default is set once, here.
        recording = self.sequence.source == "recording"
        if self.tracker.init is None:
            object.__setattr__(self, "tracker", self.tracker.model_copy(update={"init": "auto" if recording else "ground-truth"}))
        if self.sequence.image_scale is None and not recording:  # a recording's depends on its videos
            object.__setattr__(self, "sequence", self.sequence.model_copy(update={"image_scale": 1.0}))
        return self

    @property
    def run_folder(self) -> Path:
        return Path(str(self.output.folder).replace("{sequence}", self.sequence.label))


def located_errors(error: ValidationError) -> list[tuple[str, str]]:
    """Every error of a validation as (dotted key, message); a model rule's ``key: message``
    names its key below the model's."""
    located = []
    for item in error.errors():
        parts = [str(part) for part in item["loc"]]
        message = item["msg"].removeprefix("Value error, ")
        if item["type"] == "extra_forbidden":
            message = "unknown key"
        named = re.match(r"^([A-Za-z_][\w.-]*): (.*)$", message)
        if named:
            parts += named.group(1).split(".")
            message = named.group(2)
        located.append((".".join(parts), message))
    return located


def blamed_origin(key: str, origins: Sequence[tuple[str, str]]) -> str | None:
    """Where the value at the dotted ``key`` came from: the last of ``origins`` (dotted key, origin)
    that set the key, a section above it or a key below it; None if none did."""
    blamed = None
    for set_key, name in origins:
        if key and (key == set_key or key.startswith(set_key + ".") or set_key.startswith(key + ".")):
            blamed = name
    return blamed


def config_error(errors: Sequence[tuple[str, str]], source: str | Path, origins: Sequence[tuple[str, str]] = (),
                 causes: Mapping[int, str] | None = None) -> MmocapError:
    """One MmocapError, on one line, for every (dotted key, message) of a config.

    Each error is blamed on the last of ``origins`` (dotted key, where its value came from:
    ``--set tracker.seed=-1``, ``--evaluations``) that set its key, a section above it or a key
    below it (:func:`blamed_origin`), else on its entry in ``causes`` (error index -> origin: the
    override that brought about an error of a rule between keys), else on ``source``; errors
    from one origin share it as the error's source.
    """
    groups: dict[str, list[str]] = {}
    for index, (key, message) in enumerate(errors):
        origin = blamed_origin(key, origins) or (causes or {}).get(index) or str(source)
        groups.setdefault(origin, []).append(f"{key}: {message}" if key else message)
    if len(groups) == 1:
        origin, items = next(iter(groups.items()))
        return MmocapError("; ".join(items), source=origin)
    return MmocapError("; ".join(f"{origin}: {item}" for origin, items in groups.items() for item in items))


def set_origin(item: str, width: int = 80) -> str:
    """How a ``--set`` item is named in a message: ``--set KEY=VALUE`` on one line (control
    characters escaped) and cut to ``width`` characters, so that a 3000-character value does not
    bury the error."""
    shown = item if item.isprintable() else repr(item)[1:-1]
    return f"--set {shown if len(shown) <= width else shown[: width - 3] + '...'}"


def parse_override(item: str) -> tuple[str, Any]:
    """``section.key=value`` -> (dotted key, the value parsed as YAML); MmocapError naming ``--set``."""
    key, sep, raw = item.partition("=")
    if not sep or not key.strip():
        raise MmocapError(f"expected KEY=VALUE, got {item!r}", source="--set")
    key = key.strip()
    if any(not part.strip() for part in key.split(".")):
        raise MmocapError(f"{key}: a part of the key is empty (keys are section.key, e.g. tracker.evaluations)",
                          source=set_origin(item))
    try:
        value = load_yaml_text(raw, source=set_origin(item))
    except MmocapError as error:
        message = str(error).removeprefix(f"{error.source}: ")
        raise MmocapError(f"cannot parse the value of {key!r}: {message}", source=set_origin(item)) from None
    return key, value


def set_dotted(data: dict[str, Any], key: str, value: Any, source: str = "--set") -> dict[str, Any]:
    """A copy of the nested dict ``data`` with the dotted ``key`` set to ``value`` (sections made
    as needed, the others shared); MmocapError naming ``source`` if a part of the key is a value."""
    parts = key.split(".")
    result = dict(data)
    node = result
    for part in parts[:-1]:
        child = node.get(part)
        if child is not None and not isinstance(child, dict):
            raise MmocapError(f"{key}: {part} is not a section", source=source)
        node[part] = dict(child or {})
        node = node[part]
    node[parts[-1]] = value
    return result


def parse_track_config(data: dict[str, Any], source: str | Path, origins: Sequence[tuple[str, str]] = ()) -> TrackConfig:
    """Validate a nested dict as a :class:`TrackConfig`; one MmocapError lists every error, each
    blamed on the origin (see :func:`config_error`) that set its key, else on ``source``."""
    try:
        return TrackConfig.model_validate(data)
    except ValidationError as error:
        raise config_error(located_errors(error), source, origins) from None


def _config_errors(data: dict[str, Any]) -> list[tuple[str, str]]:
    try:
        TrackConfig.model_validate(data)
    except ValidationError as error:
        return located_errors(error)
    return []


def _causes(errors: Sequence[tuple[str, str]], stages: Sequence[tuple[dict[str, Any], str]],
            origins: Sequence[tuple[str, str]]) -> dict[int, str]:
    """For each error no origin's key accounts for (a rule between keys), the stage (the file,
    then each override applied in turn) whose data first shows it: the origin that brought it about."""
    causes = {}
    unexplained = [index for index, (key, _) in enumerate(errors) if blamed_origin(key, origins) is None]
    if not unexplained:
        return causes
    seen = [_config_errors(data) for data, _ in stages]
    for index in unexplained:
        key, message = errors[index]
        # the same error, else (its message may quote a value the overrides changed) one at the same key
        exact = [name for (_, name), found in zip(stages, seen) if (key, message) in found]
        same_key = [name for (_, name), found in zip(stages, seen) if any(k == key for k, _ in found)]
        if exact or same_key:
            causes[index] = (exact or same_key)[0]
    return causes


def load_track_config(
    path: str | Path | None = None, overrides: Sequence[str] = (), values: Mapping[str, tuple[Any, str]] | None = None
) -> TrackConfig:
    """Read a track config (the built-in default when ``path`` is None) and patch it.

    Parameters
    ----------
    path : path, optional
    overrides : sequence of str
        ``--set`` items, ``section.key=value`` with the value parsed as YAML.
    values : mapping, optional
        Dotted key -> (typed value, the option that gave it), applied after ``overrides``, as
        they are (``Path("2024-01-01")`` stays a folder name, where YAML would read a date).

    Raises
    ------
    MmocapError
        One line with every error, each blamed on the option or ``--set`` that set its key or, for
        a rule between keys (evaluations against the population), on the first whose change
        brought the error about; else on the file.
    """
    if path is None:
        # configs/default.yaml spells out the model defaults for users to copy; an installed
        # (non-editable) package without the repository falls back to the same defaults.
        path = DEFAULT_CONFIG
        data = read_yaml(path) if path.exists() else {}
    else:
        path = Path(path)
        data = read_yaml(path)
    origins = []
    stages = [(data, str(path))]
    for item in overrides:
        key, value = parse_override(item)
        data = set_dotted(data, key, value, source=set_origin(item))
        origins.append((key, set_origin(item)))
        stages.append((data, set_origin(item)))
    for key, (value, option) in (values or {}).items():
        data = set_dotted(data, key, value, source=option)
        origins.append((key, option))
        stages.append((data, option))
    try:
        return TrackConfig.model_validate(data)
    except ValidationError as error:
        errors = located_errors(error)
    raise config_error(errors, path, origins, _causes(errors, stages, origins))


def config_to_dict(config: BaseModel) -> dict[str, Any]:
    """A JSON/YAML-ready dict of a config (paths as strings)."""
    return config.model_dump(mode="json")
