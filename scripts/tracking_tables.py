"""Fill the generated blocks of docs/tracking.md from the committed sweeps.

Usage::

    python scripts/tracking_tables.py [--check]

docs/tracking.md holds measured figures only inside ``<!-- generated:NAME -->`` ...
``<!-- /generated:NAME -->`` blocks, which this script writes from the two sweeps whose runs are
committed: ``results/paper/`` (runs.csv and each run's run.json, the Intel Xeon machine) and
``results/sweeps/cmaes_lean/`` (runs.csv and each run's run.json, the AMD EPYC machine; its
accuracy and time tables are those of ``scripts/compare_arms.py``). ``--check`` writes nothing
and exits 1 when a block is not what the sweeps give (``tests/test_tracking_tables.py``).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import pandas as pd

SCRIPTS = Path(__file__).resolve().parent
ROOT = SCRIPTS.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(SCRIPTS))

import compare_arms  # noqa: E402

from mmocap.errors import MmocapError  # noqa: E402

PAGE = ROOT / "docs" / "tracking.md"
PAPER = ROOT / "results" / "paper"
LEAN = ROOT / "results" / "sweeps" / "cmaes_lean"
CONFIGURATION = {"vertices": 27393, "evaluations": 1500}
"""The configuration both sweeps share: the paper's recommendation."""


def _p(value: float) -> str:
    return f"{value:.2g}"


def _markdown(header: list[str], rows: list[list[str]]) -> str:
    rule = "| " + " | ".join(["---"] + ["---:"] * (len(header) - 1)) + " |"
    return "\n".join(["| " + " | ".join(header) + " |", rule] + ["| " + " | ".join(row) + " |" for row in rows])


def machine(folder: Path) -> str:
    """The processor and cores every run.json of a sweep names, e.g. ``AMD EPYC, 2 cores``.

    Raises
    ------
    MmocapError
        The runs name more than one machine.
    """
    import json

    names = {(record["machine"]["cpu"], record["machine"]["cores"])
             for record in (json.loads(path.read_text()) for path in sorted(folder.glob("runs/*/run.json")))}
    if len(names) != 1:
        raise MmocapError(f"the runs name {len(names)} machines, not one", source=folder)
    cpu, cores = names.pop()
    return f"{cpu}, {cores} cores"


def paper_arms() -> pd.DataFrame:
    """The paper sweep's runs at :data:`CONFIGURATION`, in the columns of :func:`compare_arms.load_arm_runs`."""
    table = compare_arms.load_arm_runs(PAPER)
    runs = pd.read_csv(PAPER / "runs.csv")
    runs = runs[runs["status"] == "complete"].reset_index(drop=True)
    keep = (runs["vertices"] == CONFIGURATION["vertices"]) & (runs["evaluations"] == CONFIGURATION["evaluations"])
    return table[keep.to_numpy()].reset_index(drop=True)


def _summary_rows(table: pd.DataFrame, names: dict[str, str]) -> list[list[str]]:
    rows = []
    for arm, name in names.items():
        errors = table[table["arm"] == arm]["error"]
        rows.append([name, f"{errors.mean():.1f}", f"{errors.median():.1f}", f"{errors.max():.1f}", str(len(errors))])
    return rows


def _paired(table: pd.DataFrame, arm: str, reference: str) -> pd.Series:
    errors = {name: table[table["arm"] == name].set_index(["sequence", "seed"])["error"] for name in (arm, reference)}
    return errors[arm] - errors[reference]


def default_block() -> str:
    """The default against the paper's search (results/paper) and hierarchical CMA-ES against it (cmaes_lean)."""
    paper, lean = paper_arms(), compare_arms.load_arm_runs(LEAN)
    header = ["at 1500 evaluations, 27,393 vertices", "mean", "median", "worst run", "runs"]
    first = _summary_rows(paper, {"flat-cmaes": "flat CMA-ES (the paper's search)",
                                  "default": "**flat PSO from a constant-velocity start (the default)**"})
    second = _summary_rows(lean, {"full": "flat CMA-ES (the paper's search)",
                                  "hierarchical-full": "hierarchical CMA-ES (the default until 2026-12-15)"})
    return "\n\n".join([
        f"`results/paper/` ({machine(PAPER)}), its two arms at this configuration:",
        _markdown(header, first),
        compare_arms.sign_test(_paired(paper, "default", "flat-cmaes"), "the default", "flat CMA-ES") + ".",
        f"`results/sweeps/cmaes_lean/` ({machine(LEAN)}), the same configuration:",
        _markdown(header, second),
        compare_arms.sign_test(_paired(lean, "hierarchical-full", "full"), "hierarchical CMA-ES", "flat CMA-ES") + ".",
    ])


def frame_split_block() -> str:
    """Where the paper sweep's frames go at :data:`CONFIGURATION`: medians of run.json's split, per arm."""
    paper = paper_arms()
    names = {"default": "flat PSO, constant-velocity start (the default)", "flat-cmaes": "flat CMA-ES (the paper's)"}
    rows = []
    for arm, name in names.items():
        runs = paper[paper["arm"] == arm]
        medians = runs[["fitness", "optimizer", "bookkeeping", "frame", "share"]].median()
        rows.append([name, str(len(runs)), f"{medians['frame']:.1f}", f"{medians['fitness']:.1f}", f"{medians['optimizer']:.1f}",
                     f"{medians['bookkeeping']:.1f}", f"{medians['share']:.1f} %"])
    header = ["search", "runs", "frame", "fitness", "optimiser", "bookkeeping", "optimiser + bookkeeping"]
    return f"`results/paper/` ({machine(PAPER)}), medians over the runs, ms a frame:\n\n" + _markdown(header, rows)


def hierarchy_time_block() -> str:
    """The cmaes_lean sweep: a flat against a hierarchical frame, both by pycma's full CMA-ES."""
    table = compare_arms.load_arm_runs(LEAN)
    both = table[table["arm"].isin(["full", "hierarchical-full"])]
    return f"Median ms per frame over each arm's runs ({machine(LEAN)}, run.json):\n\n" + compare_arms.time_table(both)


def lean_block() -> str:
    """The cmaes_lean sweep, flat search: full CMA-ES against the lean sep-CMA-ES, accuracy and time."""
    table = compare_arms.load_arm_runs(LEAN)
    flat = table[table["arm"].isin(["full", "lean"])]
    accuracy, test = compare_arms.accuracy_table(flat, "full")
    times = compare_arms.time_table(flat)
    return (f"`results/sweeps/cmaes_lean/` ({machine(LEAN)}), mean error (mm) per sequence over the seeds:\n\n{accuracy}\n\n"
            f"{test}.\n\nMedian ms per frame over each arm's runs (run.json):\n\n{times}")


def hierarchical_block() -> str:
    """The cmaes_lean sweep, hierarchical search: its stages by pycma's full CMA-ES against the lean sep-CMA-ES."""
    table = compare_arms.load_arm_runs(LEAN)
    stages = table[table["arm"].isin(["hierarchical-full", "hierarchical-lean"])]
    accuracy, test = compare_arms.accuracy_table(stages, "hierarchical-full")
    friedman = compare_arms.accuracy_table(table, "full")[1].splitlines()[0]  # the sign tests are below, two arms at a time
    times = compare_arms.time_table(stages)
    return (f"Mean error (mm) per sequence over the seeds:\n\n{accuracy}\n\n{test}. Over all four arms of the sweep: "
            f"{friedman}.\n\nMedian ms per frame (run.json):\n\n{times}")


def machines_block() -> str:
    """One run of the same config on both machines: flat CMA-ES, S1_Walking, seed 0."""
    paper, lean = paper_arms(), compare_arms.load_arm_runs(LEAN)

    def error(table: pd.DataFrame, arm: str) -> float:
        row = table[(table["arm"] == arm) & (table["sequence"] == "S1_Walking") & (table["seed"] == 0)]
        return float(row["error"].iloc[0])

    return (f"The same flat CMA-ES run (S1_Walking, seed 0, {CONFIGURATION['evaluations']} evaluations, "
            f"27,393 vertices) tracked to {error(lean, 'full'):.1f} mm on the {machine(LEAN)} machine "
            f"(`results/sweeps/cmaes_lean/`) and to {error(paper, 'flat-cmaes'):.1f} mm on the {machine(PAPER)} "
            "machine (`results/paper/`).")


BLOCKS = {
    "default": default_block,
    "frame-split": frame_split_block,
    "hierarchy-time": hierarchy_time_block,
    "lean-flat": lean_block,
    "lean-hierarchical": hierarchical_block,
    "machines": machines_block,
}


def fill_blocks(page: str, blocks: dict[str, str]) -> str:
    """``page`` with the text of every ``<!-- generated:NAME -->`` block replaced by ``blocks[NAME]``.

    Raises
    ------
    MmocapError
        A block of ``blocks`` is not in the page, or the page has a block ``blocks`` does not fill.
    """
    found = re.findall(r"<!-- generated:([\w-]+) -->", page)
    for name in set(found) ^ set(blocks):
        raise MmocapError(f"block <!-- generated:{name} --> is {'not filled' if name in found else 'missing'}", source=PAGE)
    for name, text in blocks.items():
        pattern = rf"(<!-- generated:{re.escape(name)} -->\n)(?:.*?\n)?(<!-- /generated:{re.escape(name)} -->)"
        if not re.search(pattern, page, re.S):
            raise MmocapError(f"block <!-- generated:{name} --> has no end marker", source=PAGE)
        body = text.strip("\n") + "\n"
        page = re.sub(pattern, lambda match, body=body: match.group(1) + body + match.group(2), page, flags=re.S)
    return page


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--page", type=Path, default=PAGE, help="the page to fill (default %(default)s)")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if a block is not up to date")
    options = parser.parse_args(argv)
    page = options.page.read_text()
    try:
        new = fill_blocks(page, {name: make() for name, make in BLOCKS.items()})
    except MmocapError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if options.check:
        if new != page:
            print(f"{options.page} is not what the committed sweeps give: run python scripts/tracking_tables.py", file=sys.stderr)
        return int(new != page)
    from mmocap import atomic

    atomic.write_text(options.page, new)
    print(f"{options.page}: filled from {PAPER} and {LEAN}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
