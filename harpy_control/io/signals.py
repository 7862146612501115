"""A clean stop on SIGINT/SIGTERM: a flag that a loop polls instead of a dying process.

    with stop_on_signals() as stop:
        record = sim.run(q0, v0, duration, should_stop=stop.requested)
    record.save(path)               # the run so far, with status "interrupted"
    if stop:
        sys.exit(stop.exit_code)    # 130 for SIGINT, 143 for SIGTERM

Inside the block the first SIGINT or SIGTERM only sets the flag (the loop ends at its next
check and its results are written); a second signal of either kind raises
:class:`KeyboardInterrupt` at once, for a loop that does not poll. On leaving the block the
previous handlers are restored. Outside the main thread (where Python cannot install signal
handlers) the block installs nothing and the flag is never set.

:func:`sigterm_as_interrupt` is the other way to stop: for a block that does not poll (a
sweep waiting on its workers, a viewer serving a page), SIGTERM raises
:class:`KeyboardInterrupt` as Ctrl-C does, so that its ``finally`` clauses run.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

__all__ = ["StopRequest", "sigterm_as_interrupt", "stop_on_signals"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """Whether a stop was asked for, and by which signal.

    Attributes:
        signum: The first signal received, or ``None``.
    """

    def __init__(self) -> None:
        self.signum: int | None = None

    def requested(self) -> bool:
        """``True`` once a signal has arrived (cheap: poll it every loop step)."""
        return self.signum is not None

    def __bool__(self) -> bool:
        return self.signum is not None

    @property
    def name(self) -> str:
        """The signal's name (``"SIGINT"``), or ``""``."""
        return signal.Signals(self.signum).name if self.signum is not None else ""

    @property
    def exit_code(self) -> int:
        """The shell's code for a process ended by the signal: ``128 + signum`` (0 if none)."""
        return 128 + self.signum if self.signum is not None else 0


@contextmanager
def stop_on_signals(signals: tuple[int, ...] = _SIGNALS) -> Iterator[StopRequest]:
    """Turn ``signals`` into a :class:`StopRequest` for the duration of the block."""
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        if request.signum is not None:  # asked twice: stop now
            raise KeyboardInterrupt
        request.signum = signum

    previous = {s: signal.signal(s, handler) for s in signals}
    try:
        yield request
    finally:
        for s, old in previous.items():
            signal.signal(s, old)


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises :class:`KeyboardInterrupt` inside the block, as Ctrl-C does (in the
    main thread; elsewhere nothing changes). The previous handler is restored on leaving."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
