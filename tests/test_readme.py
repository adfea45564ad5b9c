"""The README's figures are the committed runs': each sentence is rebuilt here from the run folders.

The mutant ``readme-number`` of scripts/mutants.py types over one of them; this module must fail.
"""

from __future__ import annotations

import re
from pathlib import Path

from script_modules import load_script

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"

paper_tables = load_script("paper_tables")
compare_arms = load_script("compare_arms")
floor_tables = load_script("floor_tables")


def _flat(text: str) -> str:
    """The text with its line breaks and indentation as single spaces (the README wraps at 100)."""
    return re.sub(r"\s+", " ", text)


def test_the_paper_study_figures_are_the_paper_sweeps():
    details = paper_tables.rebuild_runs(ROOT / "results" / "paper")[1]
    cell = details[(details["vertices"] == 27393) & (details["evaluations"] == 1500)]
    default, flat = cell[cell["arm"] == "default"], cell[cell["arm"] == "flat-cmaes"]
    readme = _flat(README.read_text())
    coarse = details[(details["vertices"] == 13695) & (details["evaluations"] == 1500) & (details["arm"] == "default")]
    assert (f"At 1500 evaluations the default (13,695 vertices) tracks the six synthetic sequences (frames 6-65, seeds "
            f"0-2) to {coarse['error'].mean():.1f} mm in {coarse['frame'].mean():.0f} ms a frame on the Intel Xeon it was "
            f"measured on, and with the paper's 27,393-vertex body to {default['error'].mean():.1f} mm in "
            f"{default['frame'].mean():.0f} ms") in readme
    assert (f"(seeds 0-2, {len(details)} runs: at 1500 evaluations and 27,393 vertices the default search tracks to "
            f"{default['error'].mean():.1f} mm against {flat['error'].mean():.1f} for the paper's CMA-ES search, in "
            f"{default['frame'].mean():.0f} against {flat['frame'].mean():.0f} ms a frame)") in readme


def test_the_lean_cmaes_figures_are_the_lean_sweeps():
    table = compare_arms.load_arm_runs(ROOT / "results" / "sweeps" / "cmaes_lean")
    lean, full = table[table["arm"] == "lean"], table[table["arm"] == "full"]
    paired = lean.set_index(["sequence", "seed"])["error"] < full.set_index(["sequence", "seed"])["error"]
    readme = _flat(README.read_text())
    assert (f"tracks the paper's flat search to {lean['error'].mean():.1f} mm against {full['error'].mean():.1f} for "
            f"its full CMA-ES at 1500 evaluations, six sequences × 3 seeds, better in all {int(paired.sum())} paired runs, "
            f"and spends {lean['share'].median():.1f} % of the frame in CMA-ES and bookkeeping against "
            f"{full['share'].median():.1f} % for pycma's") in readme
    assert paired.all()


def test_the_floor_figures_are_the_floor_studys():
    runs = floor_tables.load_runs()
    cell = runs[(runs["knobs"] == "both") & (runs["evaluations"] == 1500) & (runs["vertices"] == 27393)]
    default, flat = cell[cell["search"] == "default"], cell[cell["search"] == "flat-cmaes"]
    readme = _flat(README.read_text())
    assert (f"27,393 vertices, the default search tracks to {default['joint'].mean():.1f} mm at the joint centres and "
            f"{default['marker'].mean():.1f} mm at the skin markers (the paper's search: {flat['joint'].mean():.1f} and "
            f"{flat['marker'].mean():.1f})") in readme
