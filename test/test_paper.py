"""The paper's numbers have one home, tmaze_analysis/paper.py: the report reads them there and
docs/design.md §13 shows them as `paper.section_text` renders them."""

from pathlib import Path

from tmaze_analysis import paper, report

REPO = Path(__file__).resolve().parents[1]


def test_design_section_13_shows_the_numbers_paper_py_holds():
    text = (REPO / paper.DESIGN).read_text(encoding="utf-8")
    section = text[text.index("## 13. ") : text.index("## 14. ")]
    assert paper.BLOCK.search(section), "docs/design.md §13 has no generated table"
    assert paper.refresh(text) == text, "stale: run python -m tmaze_analysis.paper"


def test_the_report_compares_with_paper_py():
    assert report.PAPER is paper.PAPER
    assert report.PAPER_DECODING_SETTING is paper.DECODING_SETTING


def test_the_section_names_every_condition_and_segment():
    table = paper.section_text()
    for name in (*paper.ABLATION, *paper.TRAJECTORY_CODING):
        assert f"`{name}`" in table, name
