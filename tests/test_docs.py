"""The threat model and the reliability promises name tests that exist (a renamed test breaks the page)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DEFINED = {
    m.group(1)
    for path in (ROOT / "tests").glob("test_*.py")
    for m in re.finditer(r"^\s*(?:async\s+)?def (test_\w+)", path.read_text(), re.MULTILINE)
}
FILES = {path.stem for path in (ROOT / "tests").glob("test_*.py")}


@pytest.mark.parametrize("page", ["SECURITY.md", "RELIABILITY.md"])
def test_every_test_a_page_names_exists(page):
    named = set(re.findall(r"\b(test_\w+)", (ROOT / page).read_text())) - FILES
    assert named, f"{page} names no test"
    missing = sorted(named - DEFINED)
    assert not missing, f"{page} names tests that do not exist: {missing}"
