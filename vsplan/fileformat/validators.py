"""Validators of file values that name the dotted key (`planner.camera_points[2]`) in one line.

One rule for numbers everywhere: a number is a YAML/JSON number (int or float, not a boolean and
not a string such as "1.5"), finite, and within +-MAX_MAGNITUDE unless a tighter range is given,
so that the arithmetic that follows (squares, products in the SDP) cannot overflow. Values quoted
in messages are cut to a short excerpt.
"""

from __future__ import annotations

import difflib
import math
from typing import Any, Iterable

from vsplan.errors import VsplanError

#: Largest magnitude of any number in a file (pixels, problem units, seconds, gains).
MAX_MAGNITUDE = 1e6
#: Longest excerpt of a value quoted in a message, characters.
EXCERPT_CHARS = 40


def one_line(text: Any, limit: int = 300) -> str:
    """`text` on one line (whitespace runs collapsed), cut to `limit` characters."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 1] + "…"


def excerpt(value: Any, limit: int = EXCERPT_CHARS) -> str:
    """A short repr of `value` for messages (never the whole of a huge value)."""
    if isinstance(value, (list, dict)) and len(value) > 8:
        return f"a {type(value).__name__} of {len(value)} items"
    return one_line(repr(value), limit)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _range(value: float, key: str, low: float, high: float, kind: str) -> None:
    shown = (lambda bound: f"{bound:g}") if kind == "a number" else str
    if value < low:
        bound = "non-negative" if low == 0 and kind == "a number" else f"{kind} >= {shown(low)}"
        raise VsplanError(f"'{key}' must be {bound} (got {excerpt(value)})")
    if value > high:
        raise VsplanError(f"'{key}' must be {kind} <= {shown(high)} (got {excerpt(value)})")


def number(value: Any, key: str, low: float = -MAX_MAGNITUDE, high: float = MAX_MAGNITUDE,
           positive: bool = False) -> float:
    """A finite number in [low, high] (and > 0 if `positive`), as float.

    Raises:
        VsplanError: naming `key`: strings, booleans, NaN, infinities and values out of range.
    """
    if isinstance(value, str):
        raise VsplanError(f"'{key}' must be a number, not a string (got {excerpt(value)})")
    if not _is_number(value):
        raise VsplanError(f"'{key}' must be a number (got {excerpt(value)})")
    if not math.isfinite(value):
        raise VsplanError(f"'{key}' must be finite (got {excerpt(value)})")
    if positive and value <= 0:
        raise VsplanError(f"'{key}' must be positive (got {value:g})")
    _range(value, key, low, high, "a number")
    return float(value)


def integer(value: Any, key: str, low: int = 0, high: int = 2 ** 31 - 1) -> int:
    """An integer in [low, high] (a float such as 2.0 or a string is refused)."""
    if not isinstance(value, int) or isinstance(value, bool):
        raise VsplanError(f"'{key}' must be an integer (got {excerpt(value)})")
    _range(value, key, low, high, "an integer")
    return value


def string(value: Any, key: str) -> str:
    """A string."""
    if not isinstance(value, str):
        raise VsplanError(f"'{key}' must be a string (got {excerpt(value)})")
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise VsplanError(f"'{key}' holds a lone surrogate {excerpt(value)}: not valid text") from None
    return value


def boolean(value: Any, key: str) -> bool:
    """true or false (not 0/1, not "yes")."""
    if not isinstance(value, bool):
        raise VsplanError(f"'{key}' must be true or false (got {excerpt(value)})")
    return value


def _suggestion(word: str, options: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else f" (expected one of {', '.join(sorted(options))})"


def choice(value: Any, key: str, options: Iterable[str]) -> str:
    """One of `options` (strings); a near miss is told the right spelling."""
    options = tuple(options)
    if value in options:
        return value
    if not isinstance(value, str):
        raise VsplanError(f"'{key}' must be one of {', '.join(options)} (got {excerpt(value)})")
    what = key.rsplit(".", 1)[-1]
    raise VsplanError(f"unknown {what} {excerpt(value)} in '{key}'{_suggestion(value, options)}")


def mapping(value: Any, key: str) -> dict:
    """A mapping (None reads as empty)."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise VsplanError(f"'{key}' must be a mapping of keys (got {excerpt(value)})")
    return value


def sequence(value: Any, key: str) -> list:
    """A list (None reads as empty)."""
    if value is None:
        return []
    if not isinstance(value, list):
        raise VsplanError(f"'{key}' must be a list (got {excerpt(value)})")
    return value


def join(where: str, key: Any) -> str:
    """The dotted key of `key` inside `where` ("" for the top level)."""
    return f"{where}.{key}" if where else str(key)


def check_keys(data: dict, where: str, allowed: Iterable[str], required: Iterable[str] = ()) -> dict:
    """Refuse unknown keys (suggesting the closest allowed one) and missing required keys.

    Args:
        data: the mapping.
        where: its dotted key ("" for the top level).
        allowed: every key the mapping may have (required ones included).
        required: keys it must have.
    """
    allowed = set(allowed)
    for key in data:
        if key not in allowed:
            raise VsplanError(f"unknown key '{join(where, one_line(key, 60))}'"
                              f"{_suggestion(str(key), allowed)}")
    for key in required:
        if key not in data:
            raise VsplanError(f"missing key '{join(where, key)}'")
    return data


def numbers(value: Any, key: str, shape: tuple[int | None, ...], low: float = -MAX_MAGNITUDE,
            high: float = MAX_MAGNITUDE) -> list:
    """Nested lists of numbers of the given shape (None: any length), each checked by `number`.

    Returns:
        The nested lists with every number as float (numpy-ready).

    Raises:
        VsplanError: naming the element, e.g. 'points_initial[3][1]'.
    """
    if not shape:
        return number(value, key, low, high)
    length = shape[0]
    if len(shape) == 1:
        described = "a list of numbers" if length is None else f"a list of {length} numbers"
    else:
        described = "a " + " x ".join("n" if s is None else str(s) for s in shape) + " list of numbers"
    if not isinstance(value, list):
        raise VsplanError(f"'{key}' must be {described} (got {excerpt(value)})")
    if length is not None and len(value) != length:
        raise VsplanError(f"'{key}' must be {described} (got {len(value)} entries)")
    return [numbers(v, f"{key}[{i}]", shape[1:], low, high) for i, v in enumerate(value)]


def unit_vector(value: Any, key: str, tolerance: float) -> list:
    """A 3-vector of numbers of norm 1 within `tolerance`, normalized.

    Raises:
        VsplanError: naming `key`: not 3 numbers, or a norm off by more than `tolerance`.
    """
    v = numbers(value, key, (3,))
    norm = math.sqrt(sum(x * x for x in v))
    if abs(norm - 1.0) > tolerance:
        raise VsplanError(f"'{key}' must be a unit vector (norm {norm:.6g})")
    return [x / norm for x in v]


def check_format(data: dict, expected: int, what: str, required: bool = True) -> None:
    """Refuse a file whose `format` is not `expected` (missing is allowed unless `required`)."""
    if "format" not in data and not required:
        return
    value = data.get("format")
    if isinstance(value, bool) or value != expected:
        raise VsplanError(f"{what} key 'format' must be {expected} (got {excerpt(value)})")
