"""The docs name real code: every function of docs/method.md's "Equation → function" table exists."""

import importlib
import re
from pathlib import Path

METHOD = Path(__file__).resolve().parent.parent / "docs" / "method.md"


def table_names() -> list[str]:
    text = METHOD.read_text()
    section = text.split("## Equation → function", 1)[1].split("\n## ", 1)[0]
    names = []
    for row in section.splitlines():
        if row.startswith("|") and "`" in row:
            cell = row.rstrip("|").split("|")[-1]
            names += re.findall(r"`([A-Za-z_][\w.]*)`", cell)
    return names


def resolve(dotted: str, module: str | None):
    """Import `vsplan.a.b.name` (or `name` relative to the last module named in the cell)."""
    if not dotted.startswith("vsplan."):
        dotted = f"{module}.{dotted}"
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attribute in parts[cut:]:
            obj = getattr(obj, attribute)
        return obj, ".".join(parts[:cut])
    raise ImportError(dotted)


def test_every_function_of_the_equation_table_exists():
    names = table_names()
    assert len(names) > 25
    module = None
    for name in names:
        obj, found_in = resolve(name, module)
        assert obj is not None, name
        module = found_in
