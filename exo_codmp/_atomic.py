"""Write files so that nothing already there is lost or half-overwritten.

Everything is written beside its destination under a temporary name, flushed, then
renamed into place (``os.replace`` is atomic on POSIX for files on one file system).
These are for files inside a folder the caller owns (a model file, a dataset's trial);
the folders and files a command writes for the user go through
:mod:`exo_codmp.output_contract`, which also checks what it replaces.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

__all__ = ["atomic_write_bytes", "atomic_write_text"]


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *,
                       mode: int | None = None) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, fsync, then
    rename); ``mode``: the file's permission bits (default: the temporary's, 0o600)."""
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode(encoding))
