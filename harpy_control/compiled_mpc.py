"""Which tick the flight MPC runs: the compiled one (``kernel/mpc_kernel.cpp``) or Python's.

The compiled tick is :meth:`FlightMPC.step <harpy_control.flight_mpc.FlightMPC.step>` on its
default solver in C++: the same linearisation, error map, targets and condensing, and the same
ProxQP dense solve (the C++ solver the ``proxsuite`` binding wraps) with the same settings,
warm start and fallback, held to the Python tick by ``tests/test_mpc_kernel.py``. It is built
at install beside the step kernel (``harpy_control/_harpy_mpc``); the Python tick is the
readable reference and the fallback.

``HARPY_MPC`` (or ``FlightMPC(implementation=...)``) chooses, as
:mod:`harpy_control.compiled` describes: ``python``, ``compiled`` or ``auto``. The compiled
tick exists for ProxQP only; any other solver runs the Python tick.
"""

from __future__ import annotations

from types import ModuleType

from harpy_control.compiled import CompiledModule

__all__ = ["MPC", "MPC_ENV", "compiled_mpc_error", "load_mpc_kernel"]

MPC_ENV = "HARPY_MPC"
"""Environment variable: ``python`` forces the Python tick, ``compiled`` requires the compiled
one; unset (or ``auto``): the compiled one where it loads."""

MPC = CompiledModule("_harpy_mpc", MPC_ENV, "the compiled MPC")


def compiled_mpc_error() -> str | None:
    """Why the compiled MPC tick does not load here (``None``: it does)."""
    return MPC.error()


def load_mpc_kernel(choice: str | None = None) -> ModuleType | None:
    """The compiled tick's module to use, or ``None`` for the Python tick: ``choice`` (or
    ``$HARPY_MPC``) ``python``, ``compiled`` or ``auto``.

    Raises:
        ScenarioError: An unknown choice, or ``compiled`` where the module does not load.
    """
    return MPC.load(choice)
