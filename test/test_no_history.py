"""No page, comment or docstring cites the project's history: no commit hash, no issue number.

The code and its documentation say what is and why; how it came to be is the version history's
job (CONTRIBUTING.md, "Commits"). Scanned: README.md, CONTRIBUTING.md and every page under docs/
(their whole text), and the comments and docstrings of every Python file of the packages, the
tests, the launch files and setup.py (not their other strings: a test's fixture may hold a
SHA-256, the report's CSS a colour).

What counts as a commit hash: a lowercase hex word of 7 to 40 characters with at least one digit
and one letter (so neither "deadbeef" nor a number), standing alone: not part of a longer name
joined by "-", "_", "/", "." or "#" (the data directory config/agents/paper-2956b1d keeps its
name, and a path or name that holds it is a path, not a citation; "#a1b2c3" is a colour). Data
files (results.json, provenance.json) record the commit they came from and are not prose.
What counts as an issue number: the word issue (or issues) followed by a number, with a space,
a hyphen or a "#" between, or "#" and a number standing alone.
"""

import ast
import io
import re
import tokenize
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HASH = re.compile(r"(?<![\w./#-])(?=[0-9a-f]*[0-9])(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}(?![\w/-])")
ISSUE = re.compile(r"\bissues?[ -]#?\d+\b|(?<![\w&#/])#\d+\b", re.IGNORECASE)


def pages() -> list[Path]:
    return [REPO / "README.md", REPO / "CONTRIBUTING.md", *sorted((REPO / "docs").rglob("*.md"))]


def python_files() -> list[Path]:
    folders = [p for p in REPO.glob("tmaze_*") if (p / "__init__.py").is_file()]
    files = [f for d in (*folders, REPO / "test", REPO / "launch") for f in d.rglob("*.py")]
    return sorted({*files, REPO / "setup.py"})


def prose_of_python(path: Path) -> list[tuple[int, str]]:
    """(line, text) of every comment and docstring of a Python file."""
    source = path.read_text(encoding="utf-8")
    found = [
        (token.start[0], token.string)
        for token in tokenize.generate_tokens(io.StringIO(source).readline)
        if token.type == tokenize.COMMENT
    ]
    for node in ast.walk(ast.parse(source, str(path))):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            first = node.body[0] if node.body else None
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                text = first.value.value
                if isinstance(text, str):
                    found += [(first.lineno + i, t) for i, t in enumerate(text.split("\n"))]
    return found


def prose() -> list[tuple[str, int, str]]:
    out = []
    for page in pages():
        lines = page.read_text(encoding="utf-8").splitlines()
        out += [(str(page.relative_to(REPO)), i, line) for i, line in enumerate(lines, 1)]
    for path in python_files():
        out += [(str(path.relative_to(REPO)), i, t) for i, t in prose_of_python(path)]
    return out


def citations(text: str) -> list[str]:
    return [m.group(0) for pattern in (HASH, ISSUE) for m in pattern.finditer(text)]


def test_the_rules_tell_a_citation_from_a_name():
    assert citations("as in 7390ed8, and (issue 22), issue #23, see #24.") == [
        "7390ed8",
        "issue 22",
        "issue #23",
        "#24",
    ]
    for fine in (
        "config/agents/paper-2956b1d/ and the paper-2956b1d runs",
        "colour #a1b2c3d, deadbeef, 12345678, 0x1f, &#42;, SHA-256, step 3323",
        "`# type: ignore`, ## heading, issues are reported, e2e",
    ):
        assert citations(fine) == [], fine


def test_no_page_comment_or_docstring_cites_a_commit_or_an_issue():
    found = [
        f"{where}:{line}: {', '.join(cites)}"
        for where, line, text in prose()
        if (cites := citations(text))
    ]
    assert not found, "cite what it means, not the history:\n" + "\n".join(found)
