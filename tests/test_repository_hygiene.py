"""The repository stands on its own: no tracked file points at documents a reader lacks.

Flagged (case-insensitive): the private design notes ("DESIGN" + ".md"), the paper's LaTeX
source file, the private shared folder beside the checkout, the old interface labels
("contract" + " A".."F", now named in docs/architecture.md) and tracker numbers
("issue" + " 7").  Each such
reference must point at docs/ or at the module that defines the thing instead.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: Pattern of a reference to something outside the repository.  Written so that this
#: file's own text does not match it.
OUTSIDE_REFERENCE = re.compile(
    r"\bDESIGN\.md\b"
    r"|\bPAPER\.tex\b"
    r"|\.\./shared\b"
    r"|\bcontracts?[- ][A-F]\b"
    r"|\bissues? #?[0-9]+",
    re.IGNORECASE)


def outside_references(text: str) -> list[tuple[int, str]]:
    """(1-based line number, matched text) of every outside reference in ``text``."""
    return [(number, match.group(0))
            for number, line in enumerate(text.splitlines(), start=1)
            for match in OUTSIDE_REFERENCE.finditer(line)]


def _tracked_text_files() -> list[Path]:
    """Tracked files that are text (binaries - a NUL byte or not UTF-8 - are skipped)."""
    listed = subprocess.run(["git", "-C", str(REPO), "ls-files", "-z"], capture_output=True,
                            check=True).stdout.decode().split("\0")
    files = []
    for name in filter(None, listed):
        path = REPO / name
        if not path.is_file():  # deleted in the work tree, not yet committed
            continue
        data = path.read_bytes()
        if b"\0" in data[:8192]:
            continue
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:
            continue
        files.append(path)
    return files


@pytest.mark.parametrize("text, expected", [
    ("see " + "DESIGN" + ".md for the facts", ["DESIGN" + ".md"]),
    ("the reader of " + "contract" + "-D", ["contract" + "-D"]),
    ("(" + "Contract" + " E of the project)", ["Contract" + " E"]),
    ("goals (" + "issue" + " 7)", ["issue" + " 7"]),
    ("as " + "issues" + " #12 asked", ["issues" + " #12"]),
    ("text in ../" + "shared/" + "PAPER" + ".tex", ["../" + "shared", "PAPER" + ".tex"]),
])
def test_checker_flags_outside_references(text, expected):
    assert [hit for _, hit in outside_references(text)] == expected


@pytest.mark.parametrize("text", [
    "the dataset format (docs/architecture.md)",
    "a contractor's estimate; contract Z; an issue with 3 points",
    "see ray-project/ray#123 upstream",
])
def test_checker_leaves_ordinary_text_alone(text):
    assert outside_references(text) == []


def test_checker_reports_line_numbers():
    assert outside_references("ok\nok\nper " + "issue" + " 5\n") == [(3, "issue" + " 5")]


@pytest.mark.skipif(shutil.which("git") is None or not (REPO / ".git").exists(),
                    reason="needs a git checkout (the check reads git ls-files)")
def test_no_tracked_file_points_outside_the_repository():
    files = _tracked_text_files()
    assert any(path.name == "README.md" for path in files), "git ls-files listed no README.md"
    hits = [f"{path.relative_to(REPO)}:{number}: {text}"
            for path in files
            for number, text in outside_references(path.read_text(encoding="utf-8"))]
    assert not hits, ("references to documents outside the repository (point them at docs/ "
                      "or the defining module):\n" + "\n".join(hits))
