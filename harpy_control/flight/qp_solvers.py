"""The flight MPC's QP solvers, chosen by their ``qpsolvers`` name.

The MPC's QP is dense, strictly convex and bounded by a box only:

    min 1/2 U^T H U + g^T U    s.t.  lb <= U <= ub   (the box fixed for the MPC's life)

``"proxqp"`` (the default) keeps one ProxQP dense problem, set up at the first tick and only
updated (``H``, ``g``) at the next ones, warm-started from a guess: the cheapest call there is.
Any other name of a solver that ``qpsolvers`` has installed (DAQP, quadprog, OSQP, Clarabel,
...) goes through ``qpsolvers.solve_problem`` with the same guess, a new problem each tick.

Each has an iteration budget where its interface takes one, a count and never a time, so
a plan does not depend on how busy the machine is. A solve that fails (not solved, budget
spent, an error raised by the solver) returns no ``x`` and says why.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np
import proxsuite

from harpy_control.exceptions import ScenarioError

__all__ = [
    "DEFAULT_SOLVER",
    "QPSolution",
    "QPSolver",
    "available_qp_solvers",
    "make_qp_solver",
    "polish_box_qp",
]

DEFAULT_SOLVER = "proxqp"
_PROXQP_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
# the keyword of each backend's iteration budget, where qpsolvers forwards one
_BUDGET = {"osqp": "max_iter", "clarabel": "max_iter", "daqp": "iter_limit", "piqp": "max_iter",
           "qpalm": "max_iter", "scs": "max_iters", "proxqp": "max_iter"}  # fmt: skip
# accuracy where a backend's default is looser than the MPC needs (on H scaled to unit size)
_ACCURACY: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "polish": True},
    "proxqp": {"eps_abs": 1e-12},
    "scs": {"eps_abs": 1e-9, "eps_rel": 0.0},
}


def available_qp_solvers() -> list[str]:
    """Names the MPC accepts here: ``qpsolvers``' installed solvers."""
    import qpsolvers  # here: its import (scipy.sparse) is a third of a run's start-up

    return sorted(qpsolvers.available_solvers)


@dataclass(slots=True)
class QPSolution:
    """One solve.

    Attributes:
        x: The minimiser, or ``None`` when the solver did not return one.
        status: ``"solved"``, or the solver's reason.
    """

    x: np.ndarray | None
    status: str


class QPSolver(ABC):
    """A QP solver of the MPC's form, its box fixed at construction."""

    name: str

    def __init__(self, lower: np.ndarray, upper: np.ndarray, max_iter: int) -> None:
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.max_iter = int(max_iter)

    @abstractmethod
    def solve(self, H: np.ndarray, g: np.ndarray, guess: np.ndarray) -> QPSolution:
        """Minimise ``1/2 U^T H U + g^T U`` in the box, warm-started at ``guess``."""

    def reset(self) -> None:  # noqa: B027 (most solvers keep nothing between solves)
        """Forget any state kept between solves (a new flight)."""


class _ProxQP(QPSolver):
    """One ProxQP dense problem, updated each tick (never re-initialised)."""

    name = "proxqp"

    def __init__(self, lower: np.ndarray, upper: np.ndarray, max_iter: int) -> None:
        super().__init__(lower, upper, max_iter)
        self.qp = proxsuite.proxqp.dense.QP(len(self.lower), 0, 0, True)  # box only
        self.qp.settings.eps_abs = _ACCURACY["proxqp"]["eps_abs"]  # 1e-7 in U at unit scale
        # H is positive definite (smallest eigenvalue ~5e-5 at unit scale for N = 10), so
        # ProxQP's proximal term needs no 1e-6 (its default): each outer iteration shrinks
        # the warm start's error by ~rho / (lambda_min + rho), and 1e-9 takes 2 iterations
        # where 1e-6 takes 5, to a solution closer to an active-set solver's (quadprog:
        # 1e-9 against 3e-8 over a flight, N = 10)
        self.qp.settings.default_rho = 1e-9
        self.qp.settings.max_iter = self.max_iter
        self._initialised = False

    def reset(self) -> None:
        self._initialised = False

    def solve(self, H: np.ndarray, g: np.ndarray, guess: np.ndarray) -> QPSolution:
        qp = self.qp
        if self._initialised:
            qp.update(H, g)
        else:
            qp.init(H, g, None, None, None, None, None, self.lower, self.upper)
            self._initialised = True
        qp.solve(guess, None, None)
        results = qp.results
        status = results.info.status
        x = results.x
        # a solved x is in the box, so its squared norm is finite iff all its entries are
        if status == _PROXQP_SOLVED and math.isfinite(float(x @ x)):
            exact = polish_box_qp(H, g, self.lower, self.upper, x)
            return QPSolution(x.copy() if exact is None else exact, "solved")
        return QPSolution(None, f"failed ({status})")


def polish_box_qp(
    H: np.ndarray, g: np.ndarray, lower: np.ndarray, upper: np.ndarray, x: np.ndarray
) -> np.ndarray | None:
    """The exact minimiser of ``1/2 U^T H U + g^T U`` in the box on the active set of a
    converged one ``x``: the bounds ``x`` sits on (within 1e-7 of the box's size) held, the
    free entries from the stationarity ``H_ff U_f = -(g_f + H_fa U_a)``; ``None`` unless
    that point meets the KKT conditions (its free entries inside the box, the gradient
    pushing each held entry out of it), i.e. unless ``x`` had the right active set.

    Why: ProxQP's dense solver returns, for the same problem from the same start, minimisers
    that differ by ~1e-13 between solver objects (its workspace's memory), and a closed loop
    amplifies that into records that differ run to run. The polished point depends only on
    ``H``, ``g`` and the active set, so the same inputs give the same plan, bit for bit. It
    is one step, not a solver of its own: a wrong ``x`` is not repaired (``None``).
    :class:`~harpy_control.flight.mpc.FlightMPC`'s hot start takes the same step on the
    warm start before any solver: where it returns a point, that is the minimiser.
    """
    tol = 1e-7 * np.maximum(upper - lower, 1.0)
    at_lower = x <= lower + tol
    at_upper = ~at_lower & (x >= upper - tol)
    held = at_lower | at_upper
    free = ~held
    u = np.where(at_lower, lower, np.where(at_upper, upper, 0.0))
    if free.any():
        rhs = -(g[free] + H[np.ix_(free, held)] @ u[held])
        try:
            u[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
        except np.linalg.LinAlgError:
            return None
    gradient = H @ u + g
    inside = ((lower <= u) & (u <= upper))[free].all()
    pushed = (gradient[at_lower] >= 0.0).all() and (gradient[at_upper] <= 0.0).all()
    return u if inside and pushed else None


class _Qpsolvers(QPSolver):
    """Any of ``qpsolvers``' backends, a new problem each solve."""

    def __init__(self, name: str, lower: np.ndarray, upper: np.ndarray, max_iter: int) -> None:
        super().__init__(lower, upper, max_iter)
        self.name = name
        self.options = dict(_ACCURACY.get(name, {}))
        if name in _BUDGET:
            self.options[_BUDGET[name]] = self.max_iter

    def solve(self, H: np.ndarray, g: np.ndarray, guess: np.ndarray) -> QPSolution:
        import qpsolvers

        problem = qpsolvers.Problem(H, g, lb=self.lower, ub=self.upper)
        try:
            solution = qpsolvers.solve_problem(
                problem, solver=self.name, initvals=guess, **self.options
            )
        except (qpsolvers.QPError, ValueError, ArithmeticError) as exc:  # the solver refused
            return QPSolution(None, f"failed ({type(exc).__name__}: {exc})".replace("\n", " "))
        x = solution.x
        if not solution.found or x is None or not np.all(np.isfinite(x)):
            return QPSolution(None, f"failed ({self.name}: not found)")
        return QPSolution(np.array(x, dtype=float), "solved")


def _known_backends() -> set[str]:
    """Every backend ``qpsolvers`` has an interface for, installed or not (its modules
    ``qpsolvers/solvers/<name>_.py``)."""
    import pkgutil

    import qpsolvers.solvers

    return {
        m.name[:-1] for m in pkgutil.iter_modules(qpsolvers.solvers.__path__) if m.name[-1] == "_"
    }


def make_qp_solver(name: str, lower: np.ndarray, upper: np.ndarray, max_iter: int) -> QPSolver:
    """The solver called ``name`` (a ``qpsolvers`` name) for the box ``[lower, upper]``.

    Raises:
        ScenarioError: ``name`` is not one of the installed solvers (the message lists them).
    """
    if name == DEFAULT_SOLVER:  # ProxQP is a dependency: no need to ask qpsolvers
        return _ProxQP(lower, upper, max_iter)
    installed = available_qp_solvers()
    if name not in installed:
        how = (
            f"'{name}' is a qpsolvers backend not installed here (pip install {name})"
            if name in _known_backends()
            else f"'{name}' is not a qpsolvers solver name"
        )
        raise ScenarioError(f"mpc solver: {how}; installed: {', '.join(installed)}")
    return _Qpsolvers(name, lower, upper, max_iter)


class ConeQP:
    """The MPC's QP with the thrusters' cone as rows ``C U <= 0`` beside its box (the cone
    linearised at the torso's pitch, :class:`~harpy_control.flight.mpc.FlightMPC`'s
    ``thrust_cone``): one ProxQP dense problem with ``len(C)`` inequalities, each solve
    polished on its active set (:func:`polish_qp`) so that the same inputs give the same
    plan, bit for bit, as :func:`polish_box_qp` does for the box alone.

    Args:
        lower: The box's lower bounds (n,).
        upper: The box's upper bounds (n,).
        rows: How many rows ``C`` has.
        max_iter: ProxQP's iteration budget.
    """

    name = "proxqp"

    def __init__(self, lower: np.ndarray, upper: np.ndarray, rows: int, max_iter: int) -> None:
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.rows = int(rows)
        self.max_iter = int(max_iter)

    def reset(self) -> None:
        """Nothing is kept between solves (a new problem each, its workspace fresh)."""

    def solve(self, H: np.ndarray, g: np.ndarray, C: np.ndarray, guess: np.ndarray) -> QPSolution:
        """Minimise ``1/2 U^T H U + g^T U`` in the box with ``C U <= 0``, from ``guess``."""
        n = len(self.lower)
        qp = proxsuite.proxqp.dense.QP(n, 0, self.rows, True)
        qp.settings.eps_abs = _ACCURACY["proxqp"]["eps_abs"]
        qp.settings.default_rho = 1e-9
        qp.settings.max_iter = self.max_iter
        below = np.full(self.rows, -1e20)
        qp.init(H, g, None, None, C, below, np.zeros(self.rows), self.lower, self.upper)
        qp.solve(guess, None, None)
        x = qp.results.x
        if qp.results.info.status != _PROXQP_SOLVED or not math.isfinite(float(x @ x)):
            return QPSolution(None, f"failed ({qp.results.info.status})")
        exact = polish_qp(H, g, C, self.lower, self.upper, x)
        return QPSolution(x.copy() if exact is None else exact, "solved")


def polish_qp(
    H: np.ndarray, g: np.ndarray, C: np.ndarray, lower: np.ndarray, upper: np.ndarray,
    x: np.ndarray,
) -> np.ndarray | None:  # fmt: skip
    """The exact minimiser of ``1/2 U^T H U + g^T U`` in the box with ``C U <= 0`` on the
    active set of a converged one ``x`` (the bounds and rows it sits on, within 1e-7 of the
    box's size): the KKT system of those held as equalities, solved; ``None`` unless that
    point meets the KKT conditions (every other bound and row satisfied, every held one's
    multiplier pushing out of the set), i.e. unless ``x`` had the right active set, or
    where the held rows are dependent. The same step as :func:`polish_box_qp`, with rows."""
    n = len(x)
    scale = np.maximum(upper - lower, 1.0)
    tol = 1e-7 * scale
    at_lower = x <= lower + tol
    at_upper = ~at_lower & (x >= upper - tol)
    row_tol = 1e-7 * (np.abs(C) @ scale)
    on_row = C @ x >= -row_tol
    # every held constraint as a U <= b
    eye = np.eye(n)
    A = np.vstack((eye[at_upper], -eye[at_lower], C[on_row]))
    b = np.concatenate((upper[at_upper], -lower[at_lower], np.zeros(int(on_row.sum()))))
    m = len(A)
    kkt = np.zeros((n + m, n + m))
    kkt[:n, :n] = H
    kkt[:n, n:] = A.T
    kkt[n:, :n] = A
    try:
        sol = np.linalg.solve(kkt, np.concatenate((-g, b)))
    except np.linalg.LinAlgError:
        return None
    u, multipliers = sol[:n], sol[n:]
    if not np.all(np.isfinite(sol)) or (multipliers < -1e-9).any():
        return None
    inside = (u >= lower - tol).all() and (u <= upper + tol).all()
    if not inside or (C @ u > row_tol).any():
        return None
    return np.clip(u, lower, upper)
