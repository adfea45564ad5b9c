"""Sequence sources: where a run's frames come from, one class per kind behind one small protocol.

A source turns the ``sequence:`` section of a track config into a
:class:`mmocap.datasets.video.VideoSequence` (cameras at the working resolution, usable frames,
ground truth where there is some) and says where that sequence's masks are cached by default.
:data:`SOURCES` maps ``sequence.source`` to its source; :func:`mmocap.inputs.open_inputs` is the
only caller. A new kind of recording plugs in here: a class with ``open`` and
``default_mask_cache``, and its name in :class:`mmocap.config.SequenceConfig`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Protocol

from mmocap.errors import MmocapError


class SequenceSource(Protocol):
    """What every kind of sequence provides."""

    def open(self, spec, *, progress: bool = True, generate: bool = True):
        """The sequence a ``SequenceConfig`` names (a :class:`~mmocap.datasets.video.VideoSequence`).

        ``generate=False`` never makes data that is missing (reopening a run's sequence): an
        MmocapError says how to make it instead.
        """

    def default_mask_cache(self, spec) -> Path:
        """The mask cache folder when ``output.mask_cache_folder`` is null."""


def user_cache_folder() -> Path:
    """mmocap's folder in the user's cache (``$XDG_CACHE_HOME/mmocap``, else ``~/.cache/mmocap``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mmocap"


class SyntheticSource:
    """A built-in synthetic sequence, generated (once) into ``sequence.root`` in the HumanEva-I layout."""

    def open(self, spec, *, progress: bool = True, generate: bool = True):
        from mmocap.datasets import humaneva, synthetic
        from mmocap.datasets.realism import Realism

        subject, action = spec.name.split("_", 1)
        realism = Realism(spec.subject_mismatch, spec.calibration_error_px)
        if generate:
            root = synthetic.ensure_sequence(spec.name, spec.root, short=spec.short, progress=progress, realism=realism)
        else:
            root = synthetic.sequence_root(spec.root, spec.short, realism)
            if not synthetic.complete_marker(root / subject, action, 1).exists():
                knobs = "".join(f" --{key.replace('_', '-').removesuffix('-px')} {value:g}"
                                for key, value in realism.settings().items())
                raise MmocapError(
                    f"the run's synthetic sequence {spec.name} is not (or not completely) there; generate it again with "
                    f"`mmocap synth {spec.name} --root {spec.root}{' --short' if spec.short else ''}{knobs}`",
                    source=root / subject,
                )
        return humaneva.open_sequence(root, subject, action, spec.trial, cameras=spec.cameras, image_scale=spec.image_scale)

    def default_mask_cache(self, spec) -> Path:
        # Next to the sequences the project generated itself.
        return Path(spec.root) / "mask-cache"


class HumanEvaSource:
    """A trial in the HumanEva-I folder layout (the real dataset, or any folder laid out like it)."""

    def open(self, spec, *, progress: bool = True, generate: bool = True):
        from mmocap.datasets import humaneva

        return humaneva.open_sequence(spec.root, spec.subject, spec.action, spec.trial, cameras=spec.cameras,
                                      image_scale=spec.image_scale)

    def default_mask_cache(self, spec) -> Path:
        # Outside the data folder, which may be read-only or shared.
        return user_cache_folder() / "mask-cache"


class RecordingSource:
    """A recording folder: videos, a calibration and optional keypoints (:mod:`mmocap.datasets.recording`)."""

    def open(self, spec, *, progress: bool = True, generate: bool = True):
        from mmocap.datasets import recording

        return recording.open_recording(spec.root, cameras=spec.cameras, image_scale=spec.image_scale,
                                        calibration=spec.calibration, keypoints=spec.keypoints, take=spec.take)

    def default_mask_cache(self, spec) -> Path:
        return user_cache_folder() / "mask-cache"


SOURCES: dict[str, SequenceSource] = {
    "synthetic": SyntheticSource(),
    "humaneva": HumanEvaSource(),
    "recording": RecordingSource(),
}
