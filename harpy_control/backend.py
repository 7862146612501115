"""Choosing between a compiled twin and its Python reference: one loader for every twin.

Four parts of the framework have a compiled twin, built at install (``kernel/``, nanobind)
and held to the Python by the tests in ``tests/twins/``: the simulation's step kernel
(:mod:`sim.physics.compiled_kernel`), the legs' IK (:class:`harpy_control.robot.leg_ik.LegIK`),
the ERG's update (:class:`harpy_control.erg.governor.ExplicitReferenceGovernor`) and the
flight MPC's tick (:class:`harpy_control.flight.mpc.FlightMPC`). The Python is the readable
reference and the fallback. Each is declared once, as a :class:`CompiledTwin` beside its
Python, and chosen by a ``backend`` argument of the class that uses it (the
:class:`~sim.loop.simulator.Simulator`, and each controller that holds one):

- ``"python"``: the Python reference;
- ``"compiled"``: the twin, or a :class:`~harpy_control.exceptions.ScenarioError` that says
  why it does not load;
- ``"auto"``: the twin where it loads, else the Python, and one line that says so
  (:func:`fallback_notice`), once per process for all the twins that fell back.

``backend=None`` (the default everywhere) takes the twin's environment variable
(``HARPY_KERNEL``, ``HARPY_IK``, ``HARPY_ERG``, ``HARPY_MPC``), else ``"auto"``: the
variables only set the default.
"""

from __future__ import annotations

import importlib
import os
import sys
from types import ModuleType

import pinocchio as pin  # first: the twins on libpinocchio link the one it loads

from harpy_control.exceptions import ScenarioError

__all__ = [
    "BACKENDS",
    "CompiledTwin",
    "check_backend",
    "choose_backend",
    "fallback_notice",
    "twins",
]

BACKENDS = ("auto", "compiled", "python")
"""The values of a ``backend`` argument (and of the twins' environment variables)."""

_TWINS: list[CompiledTwin] = []
_TOLD: set[str] = set()


def choose_backend(backend: str | None, env: str) -> str:
    """``backend`` (or, for ``None``, ``$env``, else ``"auto"``), checked and normalised.

    Raises:
        ScenarioError: Not one of :data:`BACKENDS` (one line naming where it came from).
    """
    source, raw = (env, os.environ.get(env, "auto")) if backend is None else ("backend", backend)
    if not isinstance(raw, str):
        raise ScenarioError(f"{source} = {raw!r}: expected 'python', 'compiled' or 'auto'")
    choice = raw.strip().lower() or "auto"
    if choice not in BACKENDS:
        raise ScenarioError(f"{source} = {raw!r}: expected 'python', 'compiled' or 'auto'")
    return choice


def check_backend(backend: str | None) -> str | None:
    """``backend`` as a class that holds twins takes it (``None``: each twin's default),
    checked when the class is made rather than when its first twin loads.

    Raises:
        ScenarioError: Not ``None`` nor one of :data:`BACKENDS`.
    """
    if backend is not None:
        choose_backend(backend, "")
    return backend


class CompiledTwin:
    """One compiled twin: its module, loaded once on first use, and the choice of it.

    Args:
        module: The compiled module's full name (``harpy_control.flight._harpy_mpc``).
        env: The environment variable of its default choice (``HARPY_MPC``).
        what: What it is, for messages (``compiled MPC tick``).

    A module built on libpinocchio says which release (``pinocchio_version``): it loads only
    against the one imported here.
    """

    def __init__(self, module: str, env: str, what: str) -> None:
        self.module, self.env, self.what = module, env, what
        self._module: ModuleType | None = None
        self._error: str | None = None
        self._tried = False
        _TWINS.append(self)

    def _load(self) -> ModuleType | None:
        if not self._tried:
            self._tried = True
            try:
                module = importlib.import_module(self.module)
            except ImportError as exc:  # not built here
                self._error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                return None
            built = getattr(module, "pinocchio_version", None)
            if built is not None and built != pin.__version__:
                self._error = f"built against Pinocchio {built}, this is {pin.__version__}"
                return None
            self._module = module
        return self._module

    def error(self) -> str | None:
        """Why the twin does not load here (``None``: it does)."""
        self._load()
        return self._error

    def load(self, backend: str | None = None) -> ModuleType | None:
        """The compiled module to use, or ``None`` for the Python (see the module's text).

        Raises:
            ScenarioError: An unknown choice, or ``"compiled"`` where the twin does not load.
        """
        choice = choose_backend(backend, self.env)
        if choice == "python":
            return None
        module = self._load()
        if module is None:
            if choice == "compiled":
                source = self.env if backend is None else "backend"
                raise ScenarioError(
                    f"{source}=compiled, but the {self.what} does not load: {self._error}"
                )
            notice = fallback_notice(self)
            if notice is not None:
                print(notice, file=sys.stderr)
        return module


def twins() -> tuple[CompiledTwin, ...]:
    """Every twin declared in this process (a module declares its own on import)."""
    return tuple(_TWINS)


def fallback_notice(falling: CompiledTwin | None = None) -> str | None:
    """One line naming every declared twin that does not load here and whose default
    (its environment variable) is ``auto``, and ``falling`` (a twin asked for with
    ``"auto"`` that did not load), or ``None`` where there is none not said yet.

    Each twin is named once per process: the first twin to fall back prints the line on
    stderr; the command line asks for it first and prints it with a run's output on
    stdout, so that stderr keeps only what went wrong.
    """
    pending = []
    for twin in _TWINS:
        if twin.what in _TOLD:
            continue
        by_default = os.environ.get(twin.env, "auto").strip().lower() in ("", "auto")
        if (by_default or twin is falling) and twin.error() is not None:
            pending.append(twin)
            _TOLD.add(twin.what)
    if not pending:
        return None
    said = "; ".join(f"{t.what} unavailable ({t.error()})" for t in pending)
    return f"harpy: {said}; using the Python path"
