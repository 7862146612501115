"""The test run's own processes, and nobody else's.

The suite starts viewers (``viz.live.server``, meshcat servers) and browsers. At the end of the run
it checks that none of *its own* is left running. "Its own" means a descendant of the pytest
process: on Linux the pytest process makes itself a child subreaper
(``PR_SET_CHILD_SUBREAPER``), so a grandchild whose parent exited is re-parented to pytest
and stays a descendant. A process that pytest did not start (a user's own ``harpy run --view``
in another checkout) is never a descendant, and nothing here looks at it, signals it or waits
on it.
"""

from __future__ import annotations

import ctypes
import os
import re
import signal
import sys
from pathlib import Path

PR_SET_CHILD_SUBREAPER = 36


def become_subreaper() -> bool:
    """Make this process adopt its orphaned descendants (Linux); False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _parents() -> dict[int, tuple[int, str, str]]:
    """Every live process: pid -> (parent pid, state letter, command line)."""
    out: dict[int, tuple[int, str, str]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            status = (entry / "status").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        ppid = re.search(r"^PPid:\s+(\d+)", status, re.M)
        state = re.search(r"^State:\s+(\S)", status, re.M)
        if ppid and state:
            out[int(entry.name)] = (int(ppid.group(1)), state.group(1), cmdline.strip())
    return out


def descendants(root: int | None = None) -> dict[int, str]:
    """Live (non-zombie) descendants of ``root`` (this process by default): pid -> command."""
    root = os.getpid() if root is None else root
    table = _parents()
    children: dict[int, list[int]] = {}
    for pid, (ppid, _, _) in table.items():
        children.setdefault(ppid, []).append(pid)
    out: dict[int, str] = {}
    stack = list(children.get(root, []))
    while stack:
        pid = stack.pop()
        _, state, cmd = table[pid]
        if state != "Z":
            out[pid] = cmd
        stack.extend(children.get(pid, []))
    return out


def kill_own(pids: dict[int, str]) -> None:
    """SIGKILL the given processes, each only if it is still a descendant of this process."""
    mine = descendants()
    for pid in pids:
        if pid in mine:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def sigint_default() -> None:
    """``preexec_fn`` of a child a test stops with Ctrl-C: SIGINT at its default, even where
    the suite was started with it ignored (a background job of a non-interactive shell),
    which the child would inherit and never be stopped by."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
