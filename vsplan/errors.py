"""The one exception type that vsplan raises for bad input: its message is a single line."""


class VsplanError(Exception):
    """Bad input or an impossible request. The message names the problem in one line."""
