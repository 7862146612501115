"""Which tick the flight MPC runs: the compiled one (``kernel/mpc_kernel.cpp``) or Python's.

The compiled tick is :meth:`FlightMPC.step <harpy_control.flight_mpc.FlightMPC.step>` on its
default solver in C++: the same linearisation, error map, targets and condensing, and the same
ProxQP dense solve (the C++ solver the ``proxsuite`` binding wraps) with the same settings,
warm start and fallback, held to the Python tick by ``tests/test_mpc_kernel.py``. It is built
at install beside the step kernel (``harpy_control/_harpy_mpc``); the Python tick is the
readable reference and the fallback.

``HARPY_MPC`` (or ``FlightMPC(implementation=...)``) chooses: ``python`` forces the Python
tick, ``compiled`` requires the compiled one, unset or ``auto`` takes it where it is built and
loads and otherwise runs on Python without a word (the step kernel's notice already says when
the compiled build is missing). The compiled tick exists for ProxQP only; any other solver
runs the Python tick. ``HARPY_KERNEL`` (the simulation's step kernel) is independent.
"""

from __future__ import annotations

import os
from types import ModuleType

from harpy_control.exceptions import ScenarioError

__all__ = ["MPC_ENV", "compiled_mpc_error", "load_mpc_kernel"]

MPC_ENV = "HARPY_MPC"
"""Environment variable: ``python`` forces the Python tick, ``compiled`` requires the compiled
one; unset (or ``auto``): the compiled one where it loads."""

_module: ModuleType | None = None
_error: str | None = None
_tried = False


def _load() -> ModuleType | None:
    global _module, _error, _tried
    if not _tried:
        _tried = True
        try:
            from harpy_control import _harpy_mpc  # type: ignore[attr-defined]
        except ImportError as exc:  # not built here
            _error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        else:
            _module = _harpy_mpc
    return _module


def compiled_mpc_error() -> str | None:
    """Why the compiled MPC tick does not load here (``None``: it does)."""
    _load()
    return _error


def load_mpc_kernel(choice: str | None = None) -> ModuleType | None:
    """The compiled tick's module to use, or ``None`` for the Python tick: ``choice`` (or
    ``$HARPY_MPC``) ``python``, ``compiled`` or ``auto``.

    Raises:
        ScenarioError: An unknown choice, or ``compiled`` where the module does not load.
    """
    raw = os.environ.get(MPC_ENV, "auto") if choice is None else choice
    choice = raw.strip().lower()
    if choice == "python":
        return None
    if choice not in ("", "auto", "compiled"):
        raise ScenarioError(f"{MPC_ENV} = {raw!r}: expected 'python', 'compiled' or 'auto'")
    module = _load()
    if module is None and choice == "compiled":
        raise ScenarioError(f"{MPC_ENV}=compiled, but the compiled MPC does not load: {_error}")
    return module
