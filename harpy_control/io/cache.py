"""A small on-disk cache of deterministic verdicts, so that a run does not pay twice for what
it found before (issue 33: start-up).

What is kept is a verdict a slow check gave on exactly these bytes, never a result a run
computes from: the key is a SHA-256 of the input and of everything the verdict depends on
(the checker's version, the source of the module that asks), one empty file per verdict.
Only success is kept, so a bad input is checked, and refused, every time.

The directory is ``$HARPY_CACHE_DIR``, else ``$XDG_CACHE_HOME/harpy``, else
``~/.cache/harpy``; ``HARPY_CACHE_DIR=""`` turns the cache off. A directory that cannot be
made or written is not an error: the check then runs, as without a cache.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["cache_dir", "digest", "remember", "remembered"]


def cache_dir() -> Path | None:
    """The cache directory (``None``: the cache is off)."""
    given = os.environ.get("HARPY_CACHE_DIR")
    if given is not None:
        return Path(given) if given else None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "harpy"


def digest(*parts: bytes | str) -> str:
    """The SHA-256 of the parts, each length-prefixed (so that no two splits collide)."""
    h = hashlib.sha256()
    for part in parts:
        data = part.encode("utf-8") if isinstance(part, str) else part
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()


def _path(kind: str, key: str) -> Path | None:
    root = cache_dir()
    return None if root is None else root / kind / key


def remembered(kind: str, key: str) -> bool:
    """Whether the verdict ``kind`` was kept for ``key`` (a :func:`digest`)."""
    path = _path(kind, key)
    return path is not None and path.is_file()


def remember(kind: str, key: str) -> None:
    """Keep the verdict ``kind`` for ``key``; silently nothing where the cache cannot be
    written."""
    path = _path(kind, key)
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}")
        tmp.touch()
        os.replace(tmp, path)
    except OSError:
        pass
