"""Writing output files without destroying data.

Rules (docs/formats.md): an output is a plain file. It is refused when it is one of the inputs
(`vsplan plan P -o P`), a symlink (not followed: the link would be replaced, its target kept), or
exists and is not a regular file (a folder, a device node such as /dev/null, a FIFO). It is written
atomically (a temporary file in the same folder renamed into place, so a reader never sees half a
file and an interrupted write leaves the old file), and created with the mode the umask gives
(0644 under the usual umask 022), like any file a program opens.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path
from typing import Iterable

from vsplan.errors import VsplanError


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _writable_folder(folder: Path, context: str) -> None:
    if not folder.is_dir():
        raise VsplanError(f"{context}: '{folder}' {'is not a folder' if folder.exists() else 'does not exist'}")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise VsplanError(f"{context}: '{folder}' is not writable")


def check_output_file(path: str | Path, inputs: Iterable[str | Path] = ()) -> Path:
    """Check, before any work, that `path` can be written as a plain output file.

    Args:
        path: the output file.
        inputs: files read by the same command, which the output must not replace.

    Raises:
        VsplanError: one line saying why not.
    """
    path = Path(path)
    for source in inputs:
        if source is not None and (_same_file(path, Path(source))
                                   or path.resolve() == Path(source).resolve()):
            raise VsplanError(f"output '{path}' is also an input: choose another output file")
    if path.is_symlink():
        raise VsplanError(f"output '{path}' is a symbolic link: give the file it points to, or another name")
    if path.exists():
        mode = path.stat().st_mode
        if stat.S_ISDIR(mode):
            raise VsplanError(f"output '{path}' is a folder; give a file name such as {path / 'plan.json'}")
        if not stat.S_ISREG(mode):
            raise VsplanError(f"output '{path}' is not a regular file (a device, FIFO or socket)")
    _writable_folder(path.parent, f"cannot write '{path}'")
    return path


def write_bytes(path: str | Path, data: bytes, inputs: Iterable[str | Path] = ()) -> None:
    """Write `data` to the plain file `path` atomically, with the umask's mode.

    Raises:
        VsplanError: when `path` is refused by check_output_file or cannot be written.
    """
    path = check_output_file(path, inputs)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies
    except OSError as exc:
        raise VsplanError(f"cannot write '{path}': {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise VsplanError(f"cannot write '{path}': {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str, inputs: Iterable[str | Path] = ()) -> None:
    """Write UTF-8 `text` like write_bytes."""
    write_bytes(path, text.encode("utf-8"), inputs)


def check_output_folder(path: str | Path) -> Path:
    """Check, without creating anything, that the folder `path` exists or can be created.

    Raises:
        VsplanError: when `path` (or the part of it that exists) is not a writable folder.
    """
    path = Path(path)
    existing = path
    while not existing.exists() and not existing.is_symlink():
        existing = existing.parent
    _writable_folder(existing, f"cannot create output folder '{path}'")
    return path


def make_output_folder(path: str | Path) -> Path:
    """Create the folder `path` (and its parents) when the work that writes into it starts."""
    path = check_output_folder(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise VsplanError(f"cannot create output folder '{path}': {exc.strerror or exc}") from None
    return path
