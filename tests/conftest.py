"""Shared pytest fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def short_sequence_root(tmp_path_factory) -> Path:
    """Dataset root holding the short built-in ``S1_Walking`` (30 frames, 7 cameras), made once per session.

    Set ``MMOCAP_TEST_SEQUENCES`` to a folder to keep it between sessions (it is only regenerated
    when incomplete).
    """
    from mmocap.datasets.synthetic import ensure_sequence

    cache = os.environ.get("MMOCAP_TEST_SEQUENCES")
    root = Path(cache) if cache else tmp_path_factory.mktemp("sequences")
    return ensure_sequence("S1_Walking", root, short=True)


@pytest.fixture(scope="session")
def tiny_recording(tmp_path_factory) -> Path:
    """A recording folder (videos, calibration, simulated keypoints, ground truth aside) of a tiny
    synthetic sequence, made once per session: read it, or copy it (``helpers.recordings.editable_copy``)."""
    from helpers.recordings import make_tiny_recording

    return make_tiny_recording(tmp_path_factory.mktemp("tiny-recording"))


@pytest.fixture(scope="session", autouse=True)
def user_cache_in_tmp(tmp_path_factory):
    """The user cache (where recordings' and HumanEva sequences' masks go by default) inside
    pytest's temporary folders, so that no test writes into the home folder."""
    saved = os.environ.get("XDG_CACHE_HOME")
    os.environ["XDG_CACHE_HOME"] = str(tmp_path_factory.mktemp("user-cache"))
    yield
    if saved is None:
        os.environ.pop("XDG_CACHE_HOME", None)
    else:
        os.environ["XDG_CACHE_HOME"] = saved
