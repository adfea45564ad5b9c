"""Sequences in the HumanEva-I layout: the reader and the synthetic generator.

- :mod:`mmocap.datasets.humaneva`: ``open_sequence(root, subject, action, trial, cameras=None)``,
  the reader of real HumanEva-I folders and of the synthetic ones alike;
- :mod:`mmocap.datasets.synthetic`: ``generate_sequence`` and ``ensure_sequence`` (the six built-in
  sequences ``S1_Walking`` ... ``S3_Gestures``), rendered by :mod:`mmocap.datasets.raster` from the
  motions of :mod:`mmocap.datasets.motion`.

The submodules are not imported here, so that importing the package stays cheap (no numba, no cv2).
File formats: ``docs/data.md``.
"""

#: The motions the generator has built in, and the six built-in sequences (subjects S1-S3).
ACTIONS = ("Walking", "Gestures")
BUILTIN_SEQUENCES = tuple(f"{subject}_{action}" for subject in ("S1", "S2", "S3") for action in ACTIONS)
