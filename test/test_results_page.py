"""The documentation's results tables are what the studies' results.json give
(`tmaze_analysis.results_page`), and every page the README points to exists and is linked."""

import json
import re
from pathlib import Path

from tmaze_analysis import results_page

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / results_page.RESULTS
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def test_every_results_table_is_generated_from_results_json():
    for page in results_page.PAGES:
        text = (REPO / page).read_text(encoding="utf-8")
        assert results_page.BLOCK.search(text), f"{page} has no generated table"
        assert results_page.refresh(text, RESULTS) == text, (
            f"{page}'s tables are stale: run python -m tmaze_analysis.results_page"
        )


def test_every_summary_is_what_the_report_writes_from_its_results():
    folders = [p for p in RESULTS.iterdir() if (p / "results.json").is_file()]
    assert folders
    for folder in folders:
        summary = (folder / "summary.md").read_text(encoding="utf-8")
        assert summary == results_page.summary_text(folder.name, RESULTS), folder.name


def test_the_joined_table_keeps_every_study_column_and_row():
    studies = ["paper", "paper-2956b1d"]
    table = results_page.joined_table(studies, RESULTS)
    assert table.header[1:] == [
        f"{study} {agent}"
        for study in studies
        for agent in json.loads((RESULTS / study / "results.json").read_text())["meta"]["agents"]
    ]
    assert all(len(row) == len(table.header) and all(row) for row in table.rows)
    short = results_page.joined_table(studies[:1], RESULTS, short=True)
    assert [row[0] for row in short.rows] == list(results_page.SHORT_ROWS)


def linked_files(page: Path) -> set[Path]:
    return {
        (page.parent / target).resolve()
        for target in LINK.findall(page.read_text(encoding="utf-8"))
        if "://" not in target
    }


def test_every_documentation_page_is_reachable_from_the_readme_and_every_link_resolves():
    seen, todo = set(), [REPO / "README.md"]
    while todo:
        page = todo.pop()
        if page in seen:
            continue
        seen.add(page)
        for target in linked_files(page):
            assert target.exists(), f"{page.relative_to(REPO)} links to missing {target}"
            if target.suffix == ".md":
                todo.append(target)
    pages = {*(REPO / "docs").rglob("*.md"), REPO / "CONTRIBUTING.md"}
    unreachable = sorted(str(p.relative_to(REPO)) for p in pages - seen)
    assert not unreachable, f"pages no link from README.md reaches: {unreachable}"


def test_the_readme_is_a_front_door():
    lines = (REPO / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 150, len(lines)


def test_the_forest_figure_is_drawn_from_the_studies_results(tmp_path):
    from tmaze_analysis.figures import plot_memory_forest
    from tmaze_analysis.results_page import FOREST_STUDIES, forest_rows

    root = Path(__file__).resolve().parents[1] / "docs" / "results"
    rows = forest_rows(FOREST_STUDIES, root)
    names = [name for name, _ in rows]
    assert names[0] == "trained agent_0" and len(names) == len(set(names))
    trained = json.loads((root / "trained" / "results.json").read_text())
    cells = dict(rows)["trained agent_0"]
    assert cells["agent"][0] == trained["behaviour"]["agent_0"]["fitness_mean"]
    reset = trained["baselines"]["state_reset"]["agent_0"]
    assert cells["state_reset"] == (reset["fitness_mean"], *reset["fitness_ci95"])
    png = plot_memory_forest(rows, tmp_path / "forest.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
