"""Helpers for tests that start mmocap in a subprocess and signal it."""

from __future__ import annotations

import signal


def default_sigint() -> None:
    """``preexec_fn`` of subprocesses that are sent Ctrl-C: a shell's background job (``cmd &``)
    starts with SIGINT ignored and its children inherit that, so restore the default for them."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
