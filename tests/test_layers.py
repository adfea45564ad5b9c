"""The package's layers: no import cycle, and no module imports one of a higher layer.

Every import counts, lazy ones inside functions too (they still make one module need another);
only imports under ``if TYPE_CHECKING:`` do not. docs/architecture.md ("Layers") draws these.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "mmocap"

#: Bottom to top; a module may import its own layer's and lower ones' (docs/architecture.md).
LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "machine", "surface_sampling", "runs_columns", "kernels.bits", "search.base", "datasets", "config_input",
     "sweep_pool"),
    ("atomic", "locks", "skeleton", "camera", "calib_checks", "kernels", "kernels.cuda_kernels"),
    ("qualisys", "calib", "body", "plan", "kernels.base", "hull", "search.stage", "fetch", "datasets.layouts"),
    ("kernels.reference", "kernels.naive", "kernels.clusters", "kernels.simd", "kernels.opencv_triangles", "kernels.cuda",
     "keypoints", "datasets.detections", "background", "floor_transfer", "datasets.mocap", "datasets.video", "datasets.motion",
     "datasets.raster", "datasets.realism",
     "keypoint_fitness", "quality", "body_image", "search.cmaes", "search.sep_cmaes", "search.flat", "search.hierarchy",
     "search.restarts", "search.previous_pass"),
    ("config", "plate", "silhouette", "datasets.synthetic", "datasets.humaneva", "datasets.recording", "datasets.listing",
     "search.pso", "search.de", "search.apf", "search"),
    ("run_folder", "arm_lengths", "sources", "mask_cache", "first_pose", "plots", "report.runs", "report.statistics",
     "report.text", "report.figures", "report.groups", "report.writer", "report", "sweep_progress", "sweep_spec"),
    ("inputs", "bench"),
    ("track", "export", "overlay", "datasets.synthetic_recording"),
    ("sweep",),
    ("cli.track", "cli.bench", "cli.data", "cli.results", "cli.sweep", "cli", "__main__"),
)


def _modules() -> dict[str, Path]:
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        found[name] = path
    found.pop("", None)  # the package's own __init__
    return found


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """The package modules ``path`` imports, lazily or not (not those only for type checking)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    branches = [b for b in ast.walk(tree) if isinstance(b, ast.If) and "TYPE_CHECKING" in ast.unparse(b.test)]
    typing_only = {id(node) for branch in branches for node in ast.walk(branch)}

    def resolve(dotted: str) -> str | None:
        name = dotted.removeprefix("mmocap").lstrip(".")
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    found = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "mmocap":
            for alias in node.names:
                found.add(resolve(f"{node.module}.{alias.name}") or resolve(node.module))
        elif isinstance(node, ast.Import):
            found.update(resolve(alias.name) for alias in node.names if alias.name.split(".")[0] == "mmocap")
    return {name for name in found if name}


def test_every_module_has_a_layer():
    layered = [name for layer in LAYERS for name in layer]
    assert len(layered) == len(set(layered))
    assert sorted(set(_modules()) - set(layered)) == [], "add the new module to LAYERS and to docs/architecture.md"
    assert sorted(set(layered) - set(_modules())) == []


def test_no_module_imports_a_higher_layer():
    modules = _modules()
    level = {name: i for i, layer in enumerate(LAYERS) for name in layer}
    upward = [f"{name} -> {target}" for name, path in modules.items() for target in _imports(path, modules)
              if target != name and level[target] > level[name] and not target.startswith(name + ".")]
    assert upward == []


def test_there_is_no_import_cycle():
    modules = _modules()
    graph = {name: {t for t in _imports(path, modules) if t != name and not t.startswith(name + ".")}
             for name, path in modules.items()}
    # A package imports its submodules to re-export them; a submodule importing its package's
    # __init__ back would be a cycle and is caught like any other.
    state: dict[str, int] = {}
    cycles = []

    def visit(name: str, trail: list[str]) -> None:
        state[name] = 1
        for target in graph[name]:
            if state.get(target) == 1:
                cycles.append(" -> ".join(trail[trail.index(target):] + [target]))
            elif target not in state:
                visit(target, trail + [target])
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    assert cycles == []
