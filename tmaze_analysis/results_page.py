"""The results tables of the documentation, generated from the studies' `results.json`.

A page marks each generated table with two comment lines:

    <!-- results: paper paper-2956b1d -->
    (the table)
    <!-- end results -->

naming folders of `docs/results/` whose `results.json` `report.summary_rows` turns into columns
(one per agent, named after its folder when the table joins several), and optionally
`| short` after the names for the few rows of `SHORT_ROWS`. `refresh` rewrites every such table
of a page, and each folder's `summary.md` (what `tmaze reproduce` writes beside its report);
`python -m tmaze_analysis.results_page [REPOSITORY]` (default: the current directory) refreshes
README.md and docs/results/README.md, and a test checks that they are fresh; it also draws
`docs/results/memory-forest.png`, each agent beside its reset twin and its controls. The pages
live in the source tree, not in an installed package: every function takes the results folder.
"""

import json
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from tmaze_analysis.report import Row, Table, markdown, summary_rows

RESULTS = Path("docs") / "results"  # relative to the repository root
PAGES = ("README.md", "docs/results/README.md")  # relative to the repository root

# The front page's rows: the agent, its reactive controls, and the memory verdict.
SHORT_ROWS = (
    "fitness (demo, mean [95 % CI])",
    "its state-reset twin",
    "blind robot (no network, its best speed)",
    "perfect memory (oracle)",
    "memoryless uniform (oracle)",
    "paired test: p (Holm p)",
    "the network carries memory",
)

BLOCK = re.compile(
    r"^<!-- results: (?P<studies>[^|>]+?)(?: \| (?P<rows>short))? -->\n"
    r"(?P<table>.*?)"
    r"^<!-- end results -->$",
    re.MULTILINE | re.DOTALL,
)


def study_rows(study: str, root: Path) -> list[Row]:
    """`summary_rows` of one folder's results.json: the header row, then one row per figure."""
    with (root / study / "results.json").open(encoding="utf-8") as f:
        return summary_rows(json.load(f))


def joined_table(studies: Sequence[str], root: Path, short: bool = False) -> Table:
    """The studies' summaries side by side, rows matched by label."""
    header: Row = [""]
    labels: list[str] = []
    cells: dict[str, Row] = {}
    for study in studies:
        head, *rows = study_rows(study, root)
        width = len(head) - 1
        header += [f"{study} {a}" if len(studies) > 1 else a for a in head[1:]]
        for label, *values in rows:
            if label not in cells:
                labels.append(label)
                cells[label] = [""] * (len(header) - 1 - width)
            cells[label] += values
        for label in labels:
            cells[label] += [""] * (len(header) - 1 - len(cells[label]))
    if short:
        labels = [label for label in labels if label in SHORT_ROWS]
    return Table(header, [[label, *cells[label]] for label in labels])


def table_text(table: Table) -> str:
    return markdown([table], Path("."))


def refresh(text: str, root: Path) -> str:
    """The page with every marked table generated afresh from results.json."""

    def generate(match: re.Match[str]) -> str:
        studies = match["studies"].split()
        table = joined_table(studies, root, short=match["rows"] == "short")
        opening = match.group(0).split("\n", 1)[0]
        return f"{opening}\n{table_text(table)}<!-- end results -->"

    return BLOCK.sub(generate, text)


def summary_text(study: str, root: Path) -> str:
    """The folder's summary.md as `report.build_report` writes it."""
    header, *rows = study_rows(study, root)
    return markdown([Table(header, rows)], root / study)


FOREST = "memory-forest.png"  # in docs/results/, drawn from FOREST_STUDIES' results.json
FOREST_STUDIES = ("trained", "trained-memory", "campaign-from-built", "paper", "memory")


def forest_rows(
    studies: Sequence[str], root: Path
) -> list[tuple[str, dict[str, tuple[float, float, float]]]]:
    """Per agent of each study: its fitness and its controls' (FOREST_SOURCES) as (mean, low,
    high) from the study's results.json."""
    from tmaze_analysis.figures import FOREST_SOURCES

    rows = []
    for study in studies:
        results = json.loads((root / study / "results.json").read_text(encoding="utf-8"))
        base = results["baselines"]
        for agent, summary in results["behaviour"].items():
            found = {
                "agent": summary,
                "state_reset": base["state_reset"].get(agent),
                "memoryless_own_pace": base["memoryless_own_pace"].get(agent),
                "blind_drive": base["blind_drive"],
            }
            cells = {
                source: (s["fitness_mean"], *s["fitness_ci95"])
                for source, _, _, _ in FOREST_SOURCES
                if (s := found[source]) is not None
            }
            rows.append((f"{study} {agent}", cells))
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    repo = Path(argv[0]) if argv else Path.cwd()
    results = repo / RESULTS
    for page in PAGES:
        path = repo / page
        path.write_text(refresh(path.read_text(encoding="utf-8"), results), encoding="utf-8")
    for folder in sorted(p for p in results.iterdir() if (p / "results.json").is_file()):
        (folder / "summary.md").write_text(summary_text(folder.name, results), encoding="utf-8")
    from tmaze_analysis.figures import plot_memory_forest

    plot_memory_forest(forest_rows(FOREST_STUDIES, results), results / FOREST)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
