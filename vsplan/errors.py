"""The one exception type that vsplan raises for bad input: its message is a single line."""

from __future__ import annotations

import functools
from typing import Callable


class VsplanError(Exception):
    """Bad input or an impossible request. The message names the problem in one line."""


def drake_guard(what: str) -> Callable:
    """Decorator of a library entry point: a SystemExit raised inside it (Drake's DRAKE_DEMAND
    reaches Python as one) leaves as a one-line VsplanError naming `what` failed, never as an exit.
    """
    def decorate(function: Callable) -> Callable:
        @functools.wraps(function)
        def guarded(*args, **kwargs):
            try:
                return function(*args, **kwargs)
            except SystemExit as exc:
                detail = " ".join(str(exc.code).split())[:200]
                raise VsplanError(f"{what} failed inside Drake: {detail}") from None
        return guarded
    return decorate
