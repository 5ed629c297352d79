"""Code cites documents the repository holds: docs/design.md by section, never the old "SPEC n"."""

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DESIGN = REPO / "docs" / "design.md"
PACKAGES = sorted(p.name for p in REPO.glob("tmaze_*") if (p / "__init__.py").is_file())
SOURCES = (*PACKAGES, "test")
CITATION = re.compile(r"docs/design\.md\s+§(\d+(?:\.\d+)?)")
HEADING = re.compile(r"^#{2,3} (\d+(?:\.\d+)?)\.? ", re.MULTILINE)
OLD_CONTRACT = re.compile(r"\bSPEC (?:section )?\d")


def cited_files() -> list[Path]:
    files = [p for d in SOURCES for p in sorted((REPO / d).rglob("*.py"))]
    return [
        *files,
        REPO / "README.md",
        REPO / "CONTRIBUTING.md",
        *sorted((REPO / "docs").rglob("*.md")),
        *(REPO / "launch").glob("*.py"),
    ]


def test_every_cited_section_exists():
    sections = set(HEADING.findall(DESIGN.read_text(encoding="utf-8")))
    missing = [
        f"{path.relative_to(REPO)}: §{number}"
        for path in cited_files()
        for number in CITATION.findall(path.read_text(encoding="utf-8"))
        if number not in sections
    ]
    assert not missing, f"citations of sections docs/design.md does not have: {missing}"


def test_sections_are_numbered_in_order():
    numbers = HEADING.findall(DESIGN.read_text(encoding="utf-8"))
    tops = [int(n) for n in numbers if "." not in n]
    assert tops == list(range(1, len(tops) + 1))
    for n in numbers:
        if "." in n:
            assert int(n.split(".")[0]) in tops


def test_nothing_cites_the_old_contract():
    found = [
        f"{path.relative_to(REPO)}:{i}"
        for path in cited_files()
        if path != Path(__file__)
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if OLD_CONTRACT.search(line)
    ]
    assert not found, f"cite docs/design.md instead of SPEC (not in the repository): {found}"
