"""The lock that makes one `vsplan batch` process the only writer of an output folder.

DIR/batch.lock holds an exclusive `fcntl.flock` lock for as long as a batch runs in DIR, and the
pid of the process that holds it (for the message a second writer gets). The operating system
releases the lock when its process ends, however it ends, so a lock file left behind by a
killed process is simply taken over. (flock is advisory and local: a folder on a network file
system shared by several machines is protected only where the file system implements it.)
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from vsplan.errors import VsplanError

LOCK_FILE = "batch.lock"


@contextmanager
def folder_lock(folder: str | Path) -> Iterator[Path]:
    """Holds DIR/batch.lock exclusively while the block runs; yields the lock file's path.

    Raises:
        VsplanError: another process holds the lock (a batch is already running in the folder).
    """
    path = Path(folder) / LOCK_FILE
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as error:
        raise VsplanError(f"cannot create the lock file '{path}': {error.strerror}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise VsplanError(f"'{folder}' is in use by another vsplan batch (pid {holder}): wait for "
                              "it to finish, or use another output folder") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        try:
            yield path
        finally:
            os.ftruncate(fd, 0)
    finally:
        os.close(fd)  # releases the lock
