"""A controller that fails, told in one line a user can act on: which controller, when,
what it raised and where (``FILE:LINE``), or which part of the contract it broke.

The whole traceback is kept on the record (:attr:`~harpy_control.io.record.Record.error`,
in memory only), which ``harpy run --debug`` prints.
"""

from __future__ import annotations

import inspect
import os
import sysconfig
import traceback
from pathlib import Path

from harpy_control.control.contract import Command, Controller

__all__ = ["contract_breach", "failure_message", "where_raised"]

#: Where the interpreter's and the installed packages' files live: a frame there is not
#: the user's line (unless no frame is anyone else's).
_LIBRARY_DIRS = tuple(
    {os.path.realpath(p) + os.sep for k in ("stdlib", "platstdlib", "purelib", "platlib")
     if (p := sysconfig.get_paths().get(k))}
)  # fmt: skip


def _shown(filename: str) -> str:
    """A file's path as a user would type it: relative to the working directory when
    inside it, else absolute."""
    path = Path(filename)
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except (ValueError, OSError):
        return filename


def where_raised(exc: BaseException, skip: int = 1) -> str:
    """``FILE:LINE`` of the line that raised ``exc``: the innermost frame of its traceback
    outside the standard library and the installed packages (the user's line that called
    NumPy, not NumPy's), else the innermost of all; ``""`` without a traceback.

    Args:
        exc: The exception, as caught.
        skip: The outermost frames to leave out (the loop's own frame that caught it).
    """
    frames = traceback.extract_tb(exc.__traceback__)[skip:]
    if not frames:
        return ""
    ours = [f for f in frames if not os.path.realpath(f.filename).startswith(_LIBRARY_DIRS)]
    frame = (ours or frames)[-1]
    return f"{_shown(frame.filename)}:{frame.lineno}"


def failure_message(name: str, when: str, exc: BaseException) -> str:
    """One line: ``controller 'NAME' failed WHEN: TYPE: MESSAGE (FILE:LINE)``.

    Args:
        name: The controller's name.
        when: ``"at t = 0.5005 s"`` or ``"in reset"``.
        exc: What it raised.
    """
    text = str(exc).replace("\n", " ") or "(no message)"
    where = where_raised(exc)
    return f"controller '{name}' failed {when}: {type(exc).__name__}: {text}" + (
        f" ({where})" if where else ""
    )


def contract_breach(controller: Controller, when: str, returned: object) -> str | None:
    """The one line of a ``step`` that returned something other than a :class:`Command`
    (naming the controller, what it returned and where its ``step`` is defined), or
    ``None`` when it returned a :class:`Command`."""
    if isinstance(returned, Command):
        return None
    step = type(controller).step
    try:
        where = f"{_shown(inspect.getsourcefile(step) or '?')}:{inspect.getsourcelines(step)[1]}"
    except (OSError, TypeError):
        where = ""
    what = "None" if returned is None else f"a {type(returned).__name__}"
    return (
        f"controller '{controller.name}' broke the contract {when}: step() must return a "
        f"Command, it returned {what}"
        + (f" ({type(controller).__qualname__}.step at {where})" if where else "")
    )
