"""scripts/paper_tables.py fills the "ours" cells of docs/paper.md, and the published page cannot drift."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest
from script_modules import load_script

from mmocap.report import write_report

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "paper.md"
PUBLISHED = ROOT / "results" / "paper"


paper_tables = load_script("paper_tables")

# (vertices, evaluations) -> per arm: errors on S1_Walking and S2_Walking (mm), frame and fitness ms
FAKE = {
    (27393, 500): {"flat-cmaes": ((40, 44), 120, 100), "default": ((20, 22), 80, 60)},
    (27393, 1500): {"flat-cmaes": ((30, 36), 330, 300), "default": ((25, 27), 200, 160)},
    (13695, 500): {"flat-cmaes": ((50, 52), 90, 70), "default": ((30, 34), 60, 45)},
}


def _fake_report(tmp_path: Path) -> Path:
    rows = []
    for (vertices, evaluations), arms in FAKE.items():
        for arm, (errors, frame_ms, eval_ms) in arms.items():
            for sequence, error in zip(("S1_Walking", "S2_Walking"), errors):
                rows.append({
                    "sequence": sequence, "vertices": vertices, "evaluations": evaluations, "strategy": "threads-simd",
                    "seed": 0, "frames": 60, "mean_error_mm": error, "eval_ms_per_frame": eval_ms,
                    "frame_ms_per_frame": frame_ms, "fps": 1000 / frame_ms, "status": "complete", "arm": arm,
                })  # fmt: skip
    pd.DataFrame(rows).to_csv(tmp_path / "runs.csv", index=False)
    write_report(tmp_path / "runs.csv")
    return tmp_path / "report"


def _outside_blocks(page: str) -> str:
    return re.sub(r"<!-- ours:([\w:-]+) -->\n.*?\n<!-- /ours:\1 -->", "<!-- block -->", page, flags=re.S)


def test_the_script_fills_our_cells_and_leaves_the_papers_alone(tmp_path):
    report = _fake_report(tmp_path)
    (tmp_path / "docs").mkdir()
    page = tmp_path / "docs" / "paper.md"
    page.write_text(PAGE.read_text())
    assert paper_tables.main(["--report", str(report), "--page", str(page), "--check"]) == 1  # not filled yet
    assert paper_tables.main(["--report", str(report), "--page", str(page)]) == 0
    text = page.read_text()
    # Summary: the paper's average (mm), rank and threads+SSE ms as typed in, then ours: mean of
    # the two sequences, rank within the arm (both sequences agree), frame ms.
    assert "| 27393 | 500 | 70.3 | 9.50 | 332 | 42.0 | 2.00 | 120 | 21.0 | 1.00 | 80 |" in text
    assert "| 13695 | 500 | 70.6 | 10.50 | 226 | 51.0 | 3.00 | 90 | 32.0 | 3.00 | 60 |" in text
    untouched = next(line for line in PAGE.read_text().split("\n") if line.startswith("| 20544 | 500 | 74.3 |"))
    assert untouched in text  # not in the fake sweep: the page's cells stay as they were
    # Table 1: frame and fitness ms per arm; the GPU column stays "not measured".
    assert "| 27393 | 1500 | 941 | 887 | 258 | 235 | 330 | 300 | 200 | 160 | not measured |" in text
    # Our Table 3 in the paper's column order; three treatments in full agreement over two blocks:
    # chi-square = n (k - 1) = 4, p = exp(-2) = 0.135.
    flat = text[text.index("<!-- ours:table3:flat-cmaes -->") : text.index("<!-- /ours:table3:flat-cmaes -->")]
    assert "| sequence | v27393 ev500 | v27393 ev1500 | v13695 ev500 |" in flat
    assert "| S2_Walking | 44.0 | 36.0 | 52.0 |" in flat
    assert "| **average** | **42.0** | **33.0** | **51.0** |" in flat and "| Friedman rank | 2.00 | 1.00 | 3.00 |" in flat
    assert "Friedman test: χ² = 4.0, df 2, p = 0.14 over 2 sequences." in flat
    assert "recommended **ev500 v27393 arm=default**" in text  # the front over both arms
    assert "![default: FPS against evaluations (Fig. 3)](../report/default/fig3_fps.png)" in text
    # Everything outside the blocks, the paper's tables among them, is as it was; a second run changes nothing.
    assert _outside_blocks(text) == _outside_blocks(PAGE.read_text())
    assert paper_tables.main(["--report", str(report), "--page", str(page), "--check"]) == 0


def test_a_page_without_a_block_is_one_line(tmp_path, capsys):
    report = _fake_report(tmp_path)
    page = tmp_path / "paper.md"
    page.write_text(PAGE.read_text().replace("<!-- /ours:summary -->", ""))
    assert paper_tables.main(["--report", str(report), "--page", str(page)]) == 2
    assert "no block <!-- ours:summary -->" in capsys.readouterr().err
    assert "<!-- ours:summary -->" in page.read_text()  # nothing written


@pytest.mark.skipif(not (PUBLISHED / "runs.csv").is_file(), reason="the paper sweep has not been run and committed yet")
def test_the_published_report_and_page_are_what_the_committed_runs_give(tmp_path):
    write_report(PUBLISHED, tmp_path / "report")
    committed = sorted(p.relative_to(PUBLISHED / "report") for p in (PUBLISHED / "report").rglob("*.csv"))
    assert committed == sorted(p.relative_to(tmp_path / "report") for p in (tmp_path / "report").rglob("*.csv"))
    for name in committed:
        assert (tmp_path / "report" / name).read_text() == (PUBLISHED / "report" / name).read_text(), name
    assert paper_tables.main(["--report", str(PUBLISHED / "report"), "--page", str(PAGE), "--check"]) == 0
