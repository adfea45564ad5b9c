"""Fill the "ours" cells and blocks of docs/paper.md from the paper sweep's report.

Usage::

    python scripts/paper_tables.py [--report results/paper/report] [--page docs/paper.md] [--check]

``mmocap report results/paper`` writes one report per arm of the sweep (``report/flat-cmaes/``,
the paper's search, and ``report/default/``, the tracker's default). This script reads their CSV
files and rewrites, in the page, only what lies between ``<!-- ours:NAME -->`` and
``<!-- /ours:NAME -->``:

- ``summary`` and ``table1`` hold tables that set the paper's columns beside ours; only the
  cells of the columns named ``<arm> ...`` are filled (rows found by their vertices and
  evaluations), the paper's cells are left as typed in;
- ``table3:<arm>``, ``friedman``, ``pareto`` and ``figures`` are written whole.

An arm without a report folder keeps its cells and blocks as they are. ``--check`` writes
nothing and exits 1 when the page is not what the report gives (the test of the published page).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mmocap.errors import MmocapError  # noqa: E402
from mmocap.report import friedman_ranks  # noqa: E402

ARMS = ("flat-cmaes", "default")
"""The arms of configs/sweep_paper.yaml, as the report's subfolders name them."""
VERTICES = (27393, 20544, 13695)
EVALUATIONS = (500, 1500, 3000, 5000)
# Per arm, the cells of the two side-by-side tables: column header suffix -> (CSV, column, format).
CELLS = {
    "summary": {"mm": ("pareto.csv", "error_mm", "{:.1f}"), "rank": ("pareto.csv", "error_rank", "{:.2f}"),
                "ms": ("pareto.csv", "frame_ms", "{:.0f}")},
    "table1": {"frame": ("times.csv", "frame_ms", "{:.0f}"), "fitness": ("times.csv", "eval_ms", "{:.0f}")},
}  # fmt: skip
FIGURES = (("fig3_fps.png", "FPS against evaluations (Fig. 3)"), ("fig4_pareto_ranks.png", "ranks of time and error (Fig. 4)"),
           ("pareto_time_error.png", "time against error"))  # fmt: skip


def _block(page: str, name: str) -> re.Match:
    match = re.search(rf"(<!-- ours:{re.escape(name)} -->\n)(.*?)(\n<!-- /ours:{re.escape(name)} -->)", page, re.S)
    if match is None:
        raise MmocapError(f"no block <!-- ours:{name} --> ... <!-- /ours:{name} -->", source="docs/paper.md")
    return match


def replace_block(page: str, name: str, content: str) -> str:
    """``page`` with the text between the markers of block ``name`` replaced by ``content``."""
    match = _block(page, name)
    return page[: match.start(2)] + content.strip("\n") + page[match.end(2) :]


def fill_cells(table: str, values: dict[tuple[int, int], dict[str, str]]) -> str:
    """A markdown table with some cells replaced.

    Parameters
    ----------
    table : str
        Header, rule and rows; the first two cells of a row are its vertices and evaluations.
    values : dict
        (vertices, evaluations) -> {column header: new cell text}. Other cells are kept.
    """
    lines = table.split("\n")
    header = [cell.strip() for cell in lines[0].strip("|").split("|")]
    out = lines[:2]
    for line in lines[2:]:
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        for column, text in values.get((int(cells[0]), int(cells[1])), {}).items():
            cells[header.index(column)] = text
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def _label(vertices: int, evaluations: int) -> str:
    return f"ev{evaluations} v{vertices}"


def _names(labels) -> str:
    return ", ".join(labels) if len(labels) else "none"


def _table3(table: pd.DataFrame) -> str:
    """Our Table 3 in the paper's layout (mm; the paper's configurations in its order, then any
    other), from table3_errors.csv."""
    paper = [_label(v, e) for v in VERTICES for e in EVALUATIONS]
    order = [c for c in paper if c in table.columns] + [c for c in table.columns if c not in paper]

    def row(name: str, values, fmt: str) -> str:
        return f"| {name} | " + " | ".join("" if math.isnan(x) else fmt.format(x) for x in values) + " |"

    sequences = [name for name in table.index if name not in ("average", "rank")]
    rows = [row(sequence, table.loc[sequence, order], "{:.1f}") for sequence in sequences]
    rows.append(row("**average**", table.loc["average", order], "**{:.1f}**"))
    if "rank" in table.index:
        rows.append(row("Friedman rank", table.loc["rank", order], "{:.2f}"))
    header = "| sequence | " + " | ".join(re.sub(r"^ev(\d+) v(\d+)", r"v\2 ev\1", c) for c in order) + " |"
    return "\n".join([header, "| --- |" + " ---: |" * len(order), *rows])


def _friedman(table: pd.DataFrame) -> str:
    blocks = table.drop(index=[i for i in ("average", "rank") if i in table.index]).dropna()
    _, statistic, pvalue = friedman_ranks(blocks) if len(blocks) else (None, math.nan, math.nan)
    if math.isnan(statistic):
        return f"not computed ({len(blocks)} complete sequences, {blocks.shape[1]} configurations)"
    return f"χ² = {statistic:.1f}, df {blocks.shape[1] - 1}, p = {pvalue:.2g} over {len(blocks)} sequences"


def _pareto(arm: str, pareto: pd.DataFrame) -> str:
    """One arm's two fronts and recommendations, from its pareto.csv."""
    text = (f"- **{arm}**: on mean time and error the front is {_names(pareto.index[pareto['front_raw']])}; "
            f"recommended **{pareto.index[pareto['recommended_raw']][0]}**.")  # fmt: skip
    if "front_ranks" in pareto.columns:
        text += (f" On ranks (Fig. 4) the front is {_names(pareto.index[pareto['front_ranks'].astype(bool)])}; "
                 f"recommended **{pareto.index[pareto['recommended_ranks'].astype(bool)][0]}**.")  # fmt: skip
    return text


def update_page(page: str, report: Path, page_folder: Path) -> str:
    """The page with every block and cell that ``report`` (a ``mmocap report`` folder) can fill;
    figures are linked relative to ``page_folder``, where the page lives."""
    found = {arm: report / arm for arm in ARMS if (report / arm / "table3_errors.csv").is_file()}
    for name, columns in CELLS.items():
        values: dict[tuple[int, int], dict[str, str]] = {}
        for arm, folder in found.items():
            for suffix, (csv, column, fmt) in columns.items():
                data = pd.read_csv(folder / csv, index_col=0)
                for _, row in data.iterrows():
                    if not pd.isna(row[column]):
                        key = (int(row["vertices"]), int(row["evaluations"]))
                        values.setdefault(key, {})[f"{arm} {suffix}"] = fmt.format(row[column])
        page = replace_block(page, name, fill_cells(_block(page, name).group(2), values))
    if not found:
        return page
    tests, fronts, figures = [], [], []
    for arm, folder in found.items():
        table = pd.read_csv(folder / "table3_errors.csv", index_col="sequence")
        page = replace_block(page, f"table3:{arm}", _table3(table) + f"\n\nFriedman test: {_friedman(table)}.")
        tests.append(f"- **{arm}**: {_friedman(table)}.")
        fronts.append(_pareto(arm, pd.read_csv(folder / "pareto.csv", index_col=0)))
        figures += [f"![{arm}: {what}]({Path(os.path.relpath(folder / name, page_folder)).as_posix()})"
                    for name, what in FIGURES if (folder / name).is_file()]  # fmt: skip
    page = replace_block(page, "friedman", "\n".join(tests))
    groups = report / "groups.csv"
    if groups.is_file():
        combined = pd.read_csv(groups, index_col="configuration")
        front = _names(combined.index[combined["front_raw"]])
        best = combined.index[combined["recommended_raw"]][0]
        fronts.append(f"- **both arms**, on mean time and error: the front is {front}; recommended **{best}**.")
    page = replace_block(page, "pareto", "\n".join(fronts))
    return replace_block(page, "figures", "\n\n".join(figures) or "No figures in the report.")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--report", type=Path, default=Path("results/paper/report"), help="the mmocap report folder")
    parser.add_argument("--page", type=Path, default=Path("docs/paper.md"), help="the page to fill")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if the page is not up to date")
    options = parser.parse_args(argv)
    if not options.report.is_dir():
        print(f"{options.report}: no report folder (run mmocap report results/paper first)", file=sys.stderr)
        return 2
    page = options.page.read_text()
    try:
        new = update_page(page, options.report, options.page.parent)
    except MmocapError as error:
        print(error, file=sys.stderr)
        return 2
    if options.check:
        if new != page:
            print(f"{options.page} is not what {options.report} gives: run python scripts/paper_tables.py", file=sys.stderr)
        return int(new != page)
    from mmocap import atomic

    atomic.write_text(options.page, new)
    print(f"{options.page}: filled from {options.report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
