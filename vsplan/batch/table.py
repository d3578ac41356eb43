"""The result table of a batch: a CSV file with one row per run, appended and flushed per row.

Rows are written in completion order (so a crash loses at most the row being written); readers
sort by run_id. Values: empty for unknown, `true`/`false` for booleans, floats with Python's
shortest round-trip repr (a value read back is bit-identical). A last line cut short by an
interruption is dropped when the table is opened again; a run_id that appears twice keeps its
first row. Any other line that is not a row of the table (a second header, a line with the wrong
number of cells or a cell of the wrong type) is skipped and its line number kept in
`damaged_lines`: its run counts as missing, so a resumed batch runs it again. Bytes that are not
UTF-8 are read as U+FFFD.
"""

from __future__ import annotations

import csv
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
    """Inverse of format_value.

    Raises:
        ValueError: the text is not a value of that type.
    """
    if text == "":
        return None
    if kind is bool:
        if text not in ("true", "false"):
            raise ValueError(f"not a boolean: {text!r}")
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
        #: 1-based line numbers of the damaged lines the last read() skipped.
        self.damaged_lines: list[int] = []

    def read(self) -> list[dict]:
        """The complete rows on disk, sorted by run_id, first row of each run_id (typed values);
        damaged lines are skipped and listed in `damaged_lines`.

        Raises:
            VsplanError: the header differs from the expected columns, or the file cannot be read.
        """
        self.damaged_lines = []
        lines = self._complete_text().split("\n")[:-1] if self.path.exists() else []
        if not lines:
            return []
        if _cells(lines[0]) != self.names:
            raise VsplanError(f"'{self.path}' has other columns than this version of vsplan writes; "
                              "use a new output folder")
        seen: dict[int, dict] = {}
        for number, line in enumerate(lines[1:], start=2):
            row = self._parse(line)
            if row is None:
                self.damaged_lines.append(number)
            else:
                seen.setdefault(row["run_id"], row)
        return [seen[k] for k in sorted(seen)]

    def _parse(self, line: str) -> dict | None:
        """The typed row of one line, or None when the line is not a row of this table."""
        cells = _cells(line)
        if cells is None or len(cells) != len(self.names):
            return None
        try:
            row = {name: parse_value(cell, kind) for name, cell, (_, kind) in zip(self.names, cells, self.columns)}
        except ValueError:
            return None
        return row if row["run_id"] is not None and row["run_id"] >= 0 else None

    def _complete_text(self) -> str:
        """The file's text without a trailing partial line (an interrupted write); bytes that are
        not UTF-8 are replaced (their line is then damaged, not fatal)."""
        try:
            text = self.path.read_text(errors="replace")
        except OSError as error:
            raise VsplanError(f"cannot read '{self.path}': {error.strerror}") from None
        if text and not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]
        return text

    def open(self) -> ResultTable:
        """Opens for appending: writes the header to a new file, and cuts a partial last line.

        Raises:
            VsplanError: the file cannot be read or written.
        """
        try:
            data = self.path.read_bytes() if self.path.exists() else b""
            complete = data.rfind(b"\n") + 1
            if complete != len(data):
                with self.path.open("r+b") as f:
                    f.truncate(complete)
            self._file = self.path.open("a", newline="")
        except OSError as error:
            raise VsplanError(f"cannot write '{self.path}': {error.strerror}") from None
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


def _cells(line: str) -> list[str] | None:
    """The CSV cells of one line, or None when it is not valid CSV."""
    try:
        return next(csv.reader([line]), [])
    except csv.Error:
        return None


def write_table(path: str | Path, columns: list[tuple[str, type]], rows: Iterable[dict]) -> None:
    """Writes a complete table (header and rows) in one go, atomically."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    if tmp.exists():
        tmp.unlink()
    with ResultTable(tmp, columns) as table:
        table.extend(rows)
    tmp.replace(path)
