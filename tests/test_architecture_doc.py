"""docs/architecture.md names only what exists: every ``swim.module:name`` (or ``:Class.attr``) in it imports."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

PAGE = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"


def named(text: str) -> list[tuple[str, str]]:
    """(module, dotted attribute) of each ``swim.x.y:name`` in ``text``."""
    return re.findall(r"(swim(?:\.\w+)+):(\w+(?:\.\w+)*)", text)


def test_every_function_the_page_names_exists():
    names = named(PAGE.read_text())
    assert len(names) >= 30  # the frame's path names a function at each step
    missing = []
    for module, attr in names:
        obj = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part, None)
        if obj is None:
            missing.append(f"{module}:{attr}")
    assert missing == []
