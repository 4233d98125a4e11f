"""The app's house rule: no module over ~500 lines unless its docstring says why."""

from __future__ import annotations

import ast
from pathlib import Path

UI = Path(__file__).resolve().parents[2] / "ui"
LIMIT = 500


def test_no_app_module_is_over_500_lines_without_a_reason_at_its_top():
    long = []
    for path in sorted(UI.glob("*.py")):
        text = path.read_text(encoding="utf-8")
        n = text.count("\n")
        doc = ast.get_docstring(ast.parse(text)) or ""
        if n > LIMIT and "lines because" not in doc:
            long.append(f"{path.name}: {n} lines")
    assert not long, long
