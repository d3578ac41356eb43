"""Reading a mapping from a YAML or JSON file, refusing what could hurt or mislead.

Refused, each with one line naming the file: what is not a regular file (a FIFO would block
forever), files over MAX_FILE_BYTES, bytes that are not UTF-8 text, YAML anchors and aliases (an
alias bomb of 2 kB expands to gigabytes), duplicate keys (YAML or JSON; the last one silently won),
nesting deeper than MAX_DEPTH, and a top level that is not a mapping.
"""

from __future__ import annotations

import json
import stat
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from vsplan.errors import VsplanError
from vsplan.fileformat.validators import excerpt, one_line

#: Largest file read, bytes (a problem with thousands of points is well below 1 MB).
MAX_FILE_BYTES = 8 * 2 ** 20
#: Deepest nesting of mappings and lists accepted (vsplan's formats need fewer than 6 levels).
MAX_DEPTH = 32


class _Refused(Exception):
    """A structural refusal while parsing (message without the file name)."""


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader without anchors and aliases, with duplicate keys and deep nesting refused."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
            line = event.start_mark.line + 1
            raise _Refused(f"YAML anchors and aliases are not allowed (line {line})")
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise _Refused(f"nested deeper than {MAX_DEPTH} levels (line {event.start_mark.line + 1})")
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if isinstance(key, (dict, list)):
                raise _Refused(f"a mapping key must be a scalar (line {key_node.start_mark.line + 1})")
            if key in seen:
                raise _Refused(f"duplicate key {excerpt(key)} (line {key_node.start_mark.line + 1})")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def _json_pairs(pairs: list[tuple[str, Any]]) -> dict:
    keys = [k for k, _ in pairs]
    for key in keys:
        if keys.count(key) > 1:
            raise _Refused(f"duplicate key {excerpt(key)}")
    return dict(pairs)


def _depth(data: Any) -> int:
    """Nesting depth of parsed data (iterative: no recursion limit)."""
    deepest, stack = 0, [(data, 1)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, (dict, list)):
            deepest = max(deepest, depth)
            stack.extend((v, depth + 1) for v in (value.values() if isinstance(value, dict) else value))
    return deepest


def _read_text(path: Path, what: str) -> str:
    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):
            raise VsplanError(f"{path}: the {what} is not a regular file")
        if info.st_size > MAX_FILE_BYTES:
            raise VsplanError(f"{path}: the {what} is larger than {MAX_FILE_BYTES // 2 ** 20} MB")
        data = path.read_bytes()
    except OSError as exc:
        raise VsplanError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    if b"\0" in data:
        raise VsplanError(f"{path}: the {what} is not a text file (it holds NUL bytes)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise VsplanError(f"{path}: the {what} is not a text file (not UTF-8 at byte {exc.start})") from None


def _parse(text: str, is_json: bool) -> Any:
    if is_json:
        data = json.loads(text, object_pairs_hook=_json_pairs)
        if _depth(data) > MAX_DEPTH:
            raise _Refused(f"nested deeper than {MAX_DEPTH} levels")
        return data
    loader = _StrictLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def read_mapping(path: str | Path, what: str = "file", syntax: str | None = None) -> dict:
    """Read a YAML file (JSON if the name ends in .json) whose top level is a mapping.

    Args:
        path: the file.
        what: what the file is, for messages ("problem file", "scenario", ...).
        syntax: "json" or "yaml" whatever the file name, or None to go by the extension.

    Raises:
        VsplanError: one line naming the file and what is wrong.
    """
    path = Path(path)
    is_json = syntax == "json" if syntax else path.suffix.lower() == ".json"
    text = _read_text(path, what)
    try:
        data = _parse(text, is_json)
    except _Refused as exc:
        raise VsplanError(f"{path}: {exc}") from None
    except RecursionError:
        raise VsplanError(f"{path}: nested too deeply") from None
    except (ValueError, yaml.YAMLError) as exc:  # JSONDecodeError is a ValueError, as is a 5000-digit int
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        detail = getattr(exc, "problem", None) or str(exc)
        raise VsplanError(f"{path}: not valid {'JSON' if is_json else 'YAML'}: "
                          f"{one_line(detail, 120)}{where}") from None
    if not isinstance(data, dict):
        got = "an empty file" if data is None else f"a {type(data).__name__}"
        raise VsplanError(f"{path}: the {what} must be a mapping of keys (got {got})")
    return data


def shipped_file(*parts: str) -> Path:
    """Path of a file shipped in the vsplan package, e.g. shipped_file("data", "fig1.yaml")."""
    return Path(str(resources.files("vsplan").joinpath(*parts)))


def shipped_files(folder: str, suffix: str = ".yaml") -> dict[str, str]:
    """Name (stem) -> path of the files ending in `suffix` shipped in vsplan/<folder>, sorted."""
    root = resources.files("vsplan").joinpath(*folder.split("/"))
    if not root.is_dir():
        return {}
    found = sorted(e.name for e in root.iterdir() if e.is_file() and e.name.endswith(suffix))
    return {name[: -len(suffix)]: str(root.joinpath(name)) for name in found}
