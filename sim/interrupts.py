"""Ctrl-C (and SIGTERM) heard by the ``harpy`` command from its first line to its last byte.

A command's life has three phases, and a signal does in each what a user who pressed Ctrl-C
wants of it:

- **setting up** (imports, loading the robot and the scenario, checking the outputs): the
  signal raises :class:`KeyboardInterrupt` at once; nothing has been written and nothing
  will be (the command says so and exits ``128 + signum``: 130 for SIGINT, 143 for SIGTERM);
- **running** (inside :meth:`Interrupts.deferred`): the signal only sets the flag that the
  loop polls (:meth:`Interrupts.requested`, before the first step and after each stretch of
  held inputs); the run ends there and what it did is written (a run stopped before its
  first step writes nothing);
- **writing** (inside the same block): the signal is noted and the outputs are finished,
  so that a record is never written without its metrics; the command then exits
  ``128 + signum``.

After the block (a viewer serving a replay until Ctrl-C) a signal raises again.

This module imports the standard library alone (as does ``sim/__init__.py``), so that
:func:`install` runs before the heavy imports (Pinocchio, NumPy, the controllers). It
replaces an inherited "ignore" too (a background job of a shell without job control starts
with SIGINT ignored: ``kill -INT`` would otherwise be lost until the loop starts). Before the
interpreter runs the command's first line, a signal is the interpreter's: it ends the
process (the shell's ``$?`` is 130 as well) and nothing is written.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

__all__ = ["Interrupts", "install"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
RAISING, DEFERRED = "raising", "deferred"


class Interrupts:
    """The command's signal handler and what it heard.

    Attributes:
        signum: The first signal received, or ``None``.
        phase: ``"raising"`` (setting up, or serving a viewer: a signal raises
            :class:`KeyboardInterrupt`) or ``"deferred"`` (:meth:`deferred`).
        installed: Whether the handler is installed (only in the main thread).
        wrote: Whether the command has written its outputs (a later signal stops a
            viewer, not the writing).
        previous: The handlers :func:`install` replaced, by signal (:meth:`restore`).
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.phase = DEFERRED  # until arm(): a signal before the caller's try is not lost
        self.installed = False
        self.wrote = False
        self.previous: dict[int, Any] = {}

    def handler(self, signum: int, frame: FrameType | None) -> None:
        """The signal handler: remember the first signal; raise while setting up."""
        if self.signum is None:
            self.signum = signum
        if self.phase == RAISING:
            raise KeyboardInterrupt

    def arm(self) -> None:
        """Enter the raising phase (inside the ``try`` that catches
        :class:`KeyboardInterrupt`); a signal heard since :func:`install` raises now."""
        self.phase = RAISING
        if self.signum is not None:
            raise KeyboardInterrupt

    def disarm(self) -> None:
        """Leave the raising phase (while the command reports how it ended: a signal then
        cannot raise out of the handler that reports)."""
        self.phase = DEFERRED

    def restore(self) -> None:
        """Give the signals back their handlers from before :func:`install` (a caller of
        ``main`` in its own process keeps its Ctrl-C)."""
        for s, old in self.previous.items():
            signal.signal(s, old)
        self.previous, self.installed = {}, False

    def requested(self) -> bool:
        """``True`` once a signal has arrived (cheap: the loop polls it)."""
        return self.signum is not None

    def __bool__(self) -> bool:
        return self.signum is not None

    @property
    def name(self) -> str:
        """The signal's name (``"SIGINT"``), or ``""``."""
        return signal.Signals(self.signum).name if self.signum is not None else ""

    @property
    def exit_code(self) -> int:
        """The shell's code for a process ended by the signal: ``128 + signum`` (130 for a
        :class:`KeyboardInterrupt` that no signal of ours raised)."""
        return 128 + self.signum if self.signum is not None else 130

    @contextmanager
    def deferred(self) -> Iterator[Interrupts]:
        """The run and its outputs: inside the block a signal only sets the flag (the loop
        polls it and ends there; the outputs are finished); on leaving, a signal raises
        again."""
        before, self.phase = self.phase, DEFERRED
        try:
            yield self
        finally:
            self.phase = before


def install(signals: tuple[int, ...] = _SIGNALS) -> Interrupts:
    """Install the command's handler for ``signals`` (SIGINT, SIGTERM) for the rest of the
    process, deferring until :meth:`Interrupts.arm` (called inside the ``try`` that catches
    :class:`KeyboardInterrupt`, so that a signal between the two is neither lost nor raised
    outside it); outside the main thread nothing is installed."""
    interrupts = Interrupts()
    if threading.current_thread() is threading.main_thread():
        interrupts.previous = {s: signal.signal(s, interrupts.handler) for s in signals}
        interrupts.installed = True
    return interrupts
