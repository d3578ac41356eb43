"""The result table of a batch: a CSV file with one row per run, appended and flushed per row.

Rows are written in completion order (so a crash loses at most the row being written); readers
sort by run_id. Values: empty for unknown, `true`/`false` for booleans, floats with Python's
shortest round-trip repr (a value read back is bit-identical). A last line cut short by an
interruption is dropped when the table is opened again; a run_id that appears twice keeps its
first row.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable
from pathlib import Path

from vsplan.errors import VsplanError


def format_value(value, kind: type) -> str:
    """One cell: '' for None/NaN, true/false, repr for floats, str otherwise."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if kind is bool:
        return "true" if value else "false"
    if kind is float:
        return repr(float(value))
    if kind is int:
        return str(int(value))
    return str(value)


def parse_value(text: str, kind: type):
    """Inverse of format_value."""
    if text == "":
        return None
    if kind is bool:
        return text == "true"
    return kind(text)


class ResultTable:
    """An append-only CSV table with a fixed header.

    Args:
        path: the CSV file.
        columns: (name, type) pairs, in order.
    """

    def __init__(self, path: str | Path, columns: list[tuple[str, type]]):
        self.path = Path(path)
        self.columns = list(columns)
        self.names = [name for name, _ in columns]
        self._file = None
        self._writer = None

    def read(self) -> list[dict]:
        """The complete rows on disk, sorted by run_id, first row of each run_id (typed values).

        Raises:
            VsplanError: when the header differs from the expected columns.
        """
        if not self.path.exists():
            return []
        rows = list(csv.reader(io.StringIO(self._complete_text())))
        if not rows:
            return []
        if rows[0] != self.names:
            raise VsplanError(f"'{self.path}' has other columns than this version of vsplan writes; "
                              "use a new output folder")
        kinds = [kind for _, kind in self.columns]
        seen: dict[int, dict] = {}
        for cells in rows[1:]:
            if len(cells) != len(self.names):
                continue
            row = {name: parse_value(cell, kind) for name, cell, kind in zip(self.names, cells, kinds)}
            seen.setdefault(row["run_id"], row)
        return [seen[k] for k in sorted(seen)]

    def _complete_text(self) -> str:
        """The file's text without a trailing partial line (an interrupted write)."""
        text = self.path.read_text()
        if text and not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]
        return text

    def open(self) -> ResultTable:
        """Opens for appending: writes the header to a new file, and cuts a partial last line."""
        complete = self._complete_text() if self.path.exists() else ""
        if self.path.exists() and complete != self.path.read_text():
            self.path.write_text(complete)
        self._file = self.path.open("a", newline="")
        self._writer = csv.writer(self._file, lineterminator="\n")
        if not complete:
            self._writer.writerow(self.names)
            self._file.flush()
        return self

    def append(self, row: dict) -> None:
        """Writes one row and flushes it to the operating system."""
        self._writer.writerow([format_value(row.get(name), kind) for name, kind in self.columns])
        self._file.flush()

    def extend(self, rows: Iterable[dict]) -> None:
        for row in rows:
            self.append(row)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = self._writer = None

    def __enter__(self) -> ResultTable:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()


def write_table(path: str | Path, columns: list[tuple[str, type]], rows: Iterable[dict]) -> None:
    """Writes a complete table (header and rows) in one go, atomically."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    if tmp.exists():
        tmp.unlink()
    with ResultTable(tmp, columns) as table:
        table.extend(rows)
    tmp.replace(path)
