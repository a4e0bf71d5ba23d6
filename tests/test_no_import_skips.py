"""A test never skips because one of the project's own modules fails to import (issue 13): only
missing shared data or missing notebooks may skip."""
import re
from pathlib import Path

TESTS = Path(__file__).resolve().parent


def test_no_test_guards_a_project_import_with_a_skip():
    bad = []
    for p in sorted(TESTS.rglob("*.py")):
        text = p.read_text()
        if re.search(r"importorskip\(\s*[\"']offroadlib", text):
            bad.append(f"{p.name}: importorskip of a project module")
        for m in re.finditer(r"except (ImportError|ModuleNotFoundError)[^\n]*\n(\s+)[^\n]*skip", text):
            bad.append(f"{p.name}: skip on {m.group(1)}")
    assert not bad, bad
