"""What a HumanEva-I-layout folder holds: subjects, trials, cameras and frame counts (``mmocap data list``).

Frame counts are those that decode, so a video cut short (a killed copy or render) shows as
truncated rather than complete; a camera whose video is shorter than the others' is named, and
so is every camera that lacks a file the reader needs (its ``.cal``, background video or sync file).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from mmocap.errors import MmocapError

_VIDEO = re.compile(r"^(?P<trial>.+)_\((?P<camera>[^)]+)\)\.avi$")


@dataclass(frozen=True)
class TrialListing:
    """One trial of one subject.

    Attributes
    ----------
    subject, trial : str
        E.g. ``"S1"`` and ``"Walking_1"``.
    frames : dict of str to (int, int)
        Per camera, in HumanEva's camera order (C1 C2 C3 BW1-BW4, then others by name): the frame
        count its video's header claims and the frames that decode.
    ground_truth : str
        ``"synthetic"`` (made by ``mmocap synth``), ``"ground truth .mat"`` / ``".c3d"``, or
        ``"no ground truth"``.
    missing : tuple of str
        The files the reader needs that are not there, relative to the subject folder
        (``Calibration_Data/C2.cal``, ``Background/Background_1_(C2).avi``, ``Sync_Data/...``).
    """

    subject: str
    trial: str
    frames: dict[str, tuple[int, int]]
    ground_truth: str
    missing: tuple[str, ...] = ()

    @property
    def short(self) -> list[str]:
        """``"<camera> <frames>"`` for each camera whose video decodes fewer frames than the longest one."""
        longest = max(decodable for _, decodable in self.frames.values())
        return [f"{name} {decodable}" for name, (_, decodable) in self.frames.items() if decodable < longest]

    @property
    def truncated(self) -> list[str]:
        """``"<camera> <decodable> of <claimed>"`` for each video cut short."""
        return [f"{name} {decodable} of {claimed}" for name, (claimed, decodable) in self.frames.items() if decodable < claimed]

    def line(self) -> str:
        """One line for a terminal: subject, trial, cameras, decodable frames (and the cameras with fewer),
        ground truth, cut videos and missing files."""
        counts = sorted({decodable for _, decodable in self.frames.values()})
        frames = f"{counts[-1]} frames" + (f" (SHORT: {', '.join(self.short)} frames)" if len(counts) > 1 else "")
        state = self.ground_truth
        if self.truncated:
            state += f"  TRUNCATED ({', '.join(self.truncated)} frames decode)"
        if self.missing:
            state += f"  MISSING {', '.join(self.missing)}"
        names = " ".join(self.frames)
        return f"{self.subject:4s} {self.trial:16s} {len(self.frames)} cameras ({names})  {frames}  {state}"


def list_trials(root: str | Path) -> list[TrialListing]:
    """Every trial under ``root`` (``<subject>/Image_Data/<Action>_<Trial>_(<Camera>).avi``).

    Raises
    ------
    MmocapError
        If ``root`` is not a folder.
    """
    from mmocap.calib import camera_order
    from mmocap.datasets.video import video_frames

    root = Path(root)
    if not root.is_dir():
        raise MmocapError("not a folder", source=root)
    listings = []
    for subject_dir in sorted(p for p in root.iterdir() if (p / "Image_Data").is_dir()):
        trials: dict[str, dict[str, tuple[int, int]]] = {}
        for video in sorted((subject_dir / "Image_Data").glob("*.avi")):
            match = _VIDEO.match(video.name)
            if match and not video.name.startswith("."):  # hidden: a writer's temporary file
                trials.setdefault(match["trial"], {})[match["camera"]] = video_frames(video)[:2]
        for trial, cameras in trials.items():
            mocap = [s for s in (".mat", ".c3d") if (subject_dir / "Mocap_Data" / f"{trial}{s}").is_file()]
            if (subject_dir / f"{trial}.complete.json").is_file():
                state = "synthetic"
            else:
                state = "ground truth " + mocap[0] if mocap else "no ground truth"
            ordered = dict(sorted(cameras.items(), key=lambda item: camera_order(item[0])))
            listings.append(TrialListing(subject_dir.name, trial, ordered, state, _missing(subject_dir, trial, ordered)))
    return listings


def _missing(subject_dir: Path, trial: str, cameras) -> tuple[str, ...]:
    """The files :func:`mmocap.datasets.humaneva.open_sequence` needs for these cameras that are not there."""
    needed = [part for camera in cameras for part in (f"Calibration_Data/{camera}.cal", f"Background/Background_1_({camera}).avi",
                                                      f"Sync_Data/{trial}_({camera}).ofs")]
    return tuple(part for part in needed if not (subject_dir / part).is_file())
