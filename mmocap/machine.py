"""A description of the machine and library versions, recorded with every run and benchmark."""

from __future__ import annotations

import os
import platform
import subprocess
from functools import lru_cache
from importlib import metadata
from pathlib import Path


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


@lru_cache(maxsize=1)
def code_version() -> dict:
    """The commit of the checkout mmocap runs from and whether its tracked files differ from it
    (``{"commit": None}`` outside a git checkout, or without git)."""
    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        if commit.returncode != 0:
            return {"commit": None}
        changed = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--", "mmocap"],
                                 capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return {"commit": None}
    return {"commit": commit.stdout.strip(), "modified": bool(changed.stdout.strip())}


@lru_cache(maxsize=1)
def machine_info() -> dict:
    """CPU model, core count, OS, Python and the versions of the numeric libraries.

    ``tbb`` is listed (None when absent) because numba's parallel strategies run on it when it is
    installed and on OpenMP otherwise, which changes their timings.
    """
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": {name: _version(name) for name in ("mmocap", "numpy", "numba", "tbb", "cma", "opencv-python-headless")},
    }

