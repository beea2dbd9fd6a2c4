"""Atomic, durable file writes: a reader never sees a half-written output file.

Each file is written to a hidden temporary file next to it and moved in place with one
os.replace, so an interruption at any point leaves the previous file (or none) or the complete
new one; the temporary file is removed on every error. Before the rename publishes it the file's
data is flushed to the disk (fsync), and the directory is flushed after it: without that, a
power loss can leave a renamed but empty file, since the rename may reach the disk before the
data. Any OSError (a full disk, a vanished directory, a permission) becomes an OutputError whose
one-line message names the file.
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
from pathlib import Path as FilePath
from typing import Any

TEMP_SUFFIX = ".tmp"


class OutputError(Exception):
    """An output file could not be written; str(error) is one line naming the file."""


def write_bytes_atomic(path: FilePath, data: bytes) -> None:
    path = FilePath(path)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
        os.chmod(tmp, 0o644)  # mkstemp makes files private; outputs are ordinary files
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        publish(FilePath(tmp), path)
    except BaseException as exc:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        if isinstance(exc, OSError):
            raise OutputError(_lost(path, exc)) from None
        raise


def publish(partial: FilePath, path: FilePath) -> None:
    """Move a complete file written at `partial` (another name in the same directory) to `path`,
    durably: the data is on the disk before the rename, and the rename before this returns.
    OSError propagates (the caller decides what an unpublished file means), once the partial
    file is removed: no partial file outlives a failed publish."""
    try:
        with open(partial, "rb") as handle:
            os.fsync(handle.fileno())
        os.replace(partial, path)
    except OSError:
        FilePath(partial).unlink(missing_ok=True)
        raise
    _fsync_directory(FilePath(path).parent)


def _fsync_directory(directory: FilePath) -> None:
    # A directory's entry (the rename) is only durable once the directory itself is flushed.
    # Some file systems cannot open or fsync a directory (EINVAL/EBADF/EACCES): the data is
    # then as durable as that file system makes renames.
    try:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_text_atomic(path: FilePath, text: str) -> None:
    write_bytes_atomic(path, text.encode())


def write_json_atomic(path: FilePath, data: Any) -> None:
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=False) + "\n")


def jsonable(value):
    """value as plain JSON data: dict keys as str, tuples as lists, numpy scalars as Python
    numbers, and a non-finite float as None (JSON has no NaN or infinity)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "item"):      # a numpy scalar
        return value.item()
    return value


def save_figure_atomic(fig, path: FilePath, *, dpi: int) -> None:
    """Render a matplotlib figure in memory (format from the suffix) and write it atomically."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format=FilePath(path).suffix.lstrip(".") or "png", dpi=dpi)
    write_bytes_atomic(path, buffer.getvalue())


def _lost(path: FilePath, exc: OSError) -> str:
    if not path.parent.is_dir():
        return f"{path}: not written: its directory {path.parent} does not exist"
    return f"{path}: not written ({exc.strerror or exc.__class__.__name__})"
