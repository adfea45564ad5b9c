"""The sweep files the sweep tests write."""

from pathlib import Path

import yaml


def write_sweep(tmp_path: Path, grid: dict, base: dict | None = None, name: str = "sweep.yaml", **extra) -> Path:
    path = tmp_path / name
    spec = {"base": base or {}, "grid": grid, "output": str(tmp_path / "out")}
    spec.update(extra)
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path
