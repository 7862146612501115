"""Writing a file atomically: a temporary file beside it, then a rename.

A reader never sees half a file, and a failed write leaves the old file (or none) in place.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from harpy_control.exceptions import HarpyError

__all__ = ["write_atomic"]


def write_atomic(
    path: str | Path,
    write: Callable[[BinaryIO], object],
    what: str = "file",
    error: type[HarpyError] = HarpyError,
) -> Path:
    """Write ``path`` through ``write(fh)`` on a temporary file, then rename it into place.

    Args:
        path: Destination.
        write: Writes the content to the open binary file it is given.
        what: What the file is, for the error message (``"record"``, ``"plot"``, ...).
        error: The exception raised when the directory cannot be written.

    Raises:
        HarpyError: (or ``error``) The destination's directory cannot be written.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise error(f"cannot write {what} '{path}': {exc.strerror}") from exc
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
