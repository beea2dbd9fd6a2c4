"""One command at a time writes into an --out directory (a sweep, or `run --overwrite`).

The lock is flock(2) on the directory itself, held for the command's life: the OS releases it
when the process ends however it ends (a SIGKILLed sweep leaves no stale lock), and no file is
added to the directory. The descriptor is not inherited by the command's workers (Python opens
descriptors non-inheritable), so a worker that outlives its sweep does not hold it either.
"""

from __future__ import annotations

import os
from pathlib import Path as FilePath

from rcvsim.util.config import ScenarioError
from rcvsim.util.numbers import PATH_CHARS_MAX, cut

try:
    import fcntl
except ImportError:          # not POSIX: no lock, as before
    fcntl = None


class OutLocked(ScenarioError):
    """Another process holds the directory; str(error) is one line."""


class OutLock:
    """A held lock on a directory; release() (or the end of the process) frees it."""

    def __init__(self, fd: int | None) -> None:
        self._fd = fd

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)

    def __enter__(self) -> OutLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def __del__(self) -> None:
        self.release()


def lock_out(directory: FilePath, *, what: str) -> OutLock:
    """Lock an existing `directory` for `what` ("sweep", "run"); OutLocked when another process
    holds it. A directory that cannot be opened is not locked (the writes then say why)."""
    if fcntl is None:
        return OutLock(None)
    try:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return OutLock(None)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise OutLocked(f"--out {cut(str(directory), limit=PATH_CHARS_MAX)}: another rcvsim command is "
                        f"writing into it; wait for it to end or use another --out") from None
    except OSError:
        os.close(fd)        # a file system without flock: no lock
        return OutLock(None)
    return OutLock(fd)
