"""MPC of the ballistic flight on the two-body pendulum (section III-C).

Each tick (100 Hz) the two-body dynamics (eq:eom_accel_dp) are linearised about the
current state and the previous input, discretised with the MPC's step, and condensed over
the horizon into a QP in the stacked inputs ``U = [u_0, ..., u_{N-1}]``:

    min  sum_{k=1}^{N} e_k^T W e_k + e_N^T P_e e_N + sum_{k=0}^{N-1} du_k^T W_u du_k
    s.t. |u_k| <= u_max,

with ``du_k = u_k - u_{k-1}`` (``u_{-1}`` the input applied last) and the tracking error

    e = [c - c_ref, phi - q_c, theta - theta_h, c' - c'_ref, phi', theta']

``c`` is the whole robot's CoM, ``phi = -(q + theta + psi_0)`` the lean of the legs' CoM
line forward of vertical (``psi_0`` its angle in the thigh frame), so ``phi - q_c`` is the
paper's ``q - q_ref`` with ``q_ref = theta - q_c`` in our sign convention: the legs hold
their landing lean whatever the torso does. The paper's ``W_e = diag(5, 20)`` weighs the
position (both components by 5) and that angle (20).

Three departures from the paper's cost, each needed for this robot (measured in
``tests/flight/test_flight_mpc.py`` and the note of issue 6):

* the CoM is tracked rather than the torso origin: the thrust moves the CoM exactly
  (``m c'' = u + m g``), while the torso origin also swings with the attitude;
* velocity rows, a small torso-pitch row about ``theta_h`` (the pitch at which the flight
  posture hangs balanced under the thrust, :meth:`FlightMPC.hover_pitch`) and rate rows.
  With the thrust at the torso, above the CoM, the attitude is a pendulum hanging from the
  thrust point; a 10-step horizon that sees only positions lets it swing without bound;
* a terminal cost ``P_e``: the discrete Riccati solution of the linearisation at the
  balanced hover, so that the 0.1 s horizon behaves like the infinite one (the paper's
  weights alone produce 0.3 N for a 20 cm error over 10 steps);
* attitude targets that lean with the reference's acceleration (:meth:`FlightMPC.tilt`:
  the rigid tilt that keeps the thrust line through the CoM, as a quadrotor's attitude
  follows its acceleration). The paper's ballistic phase has no horizontal acceleration,
  so there the targets are its own; the take-off and landing phases
  (:class:`~harpy_control.flight.jump_planner.FlightReference`'s ease-in and ease-out)
  accelerate and brake.

A tick: the linearisation in closed form (:meth:`FlightMPC._affine_model`), the
condensing into arrays allocated once (:class:`~harpy_control.flight.condensing.Condensing`),
the solve. The QP's solver is chosen by its ``qpsolvers`` name (``solver``; in a scenario
``jump.mpc.solver``): ``"proxqp"`` (default) keeps one dense ProxQP problem and only updates
it each tick, warm-started from the shifted previous plan; DAQP, quadprog, OSQP, Clarabel,
... where installed, through ``qpsolvers`` (:mod:`harpy_control.flight.qp_solvers`). Before the
solver, the *hot start* (``hot_start``, on by default) tries the warm start's active set: the
bounds the shifted plan sits on held, the rest from the stationarity, and where that point
meets the KKT conditions it is the minimiser and the solver is not called (a tick whose
active set is the last one's needs one linear solve). A failed solve
(the solver's status, or its iteration budget spent) applies the shifted previous plan and
says so in the result. The budget is a count of iterations, not a time, so a run's plans do
not depend on how busy the machine is; a solve slower than its deadline is applied all the
same and flagged ``late``.

With ProxQP the whole tick also exists in compiled code (``kernel/mpc/mpc_kernel.cpp``, the same
steps and the same C++ solver, held to this one by ``tests/twins/test_mpc_kernel.py``), which runs
where it is built and loads (:data:`MPC`, :mod:`harpy_control.backend`): ``backend`` chooses,
``HARPY_MPC`` sets its default. The compiled tick is :meth:`FlightMPC.step` on its default
solver in C++: the same linearisation, error map, targets and condensing, and the same ProxQP
dense solve (the C++ solver the ``proxsuite`` binding wraps) with the same settings, warm start
and fallback. It exists for ProxQP only; any other solver runs the Python tick, this class's
readable reference.

The paper's reference (:class:`BallisticReference`) lives in
:mod:`harpy_control.flight.references` and is importable from here; a jump's
(:class:`~harpy_control.flight.jump_planner.FlightReference`) in
:mod:`harpy_control.flight.jump_planner`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from harpy_control.backend import CompiledTwin
from harpy_control.flight.condensing import Condensing
from harpy_control.flight.qp_solvers import (
    DEFAULT_SOLVER,
    ConeQP,
    QPSolution,
    make_qp_solver,
    polish_box_qp,
)
from harpy_control.flight.references import BallisticReference
from harpy_control.flight.two_body_model import TwoBodyModel

__all__ = [
    "BallisticReference",
    "MPCResult",
    "FlightMPC",
    "PAPER_W_E",
    "PAPER_W_U",
]

MPC_ENV = "HARPY_MPC"
"""Environment variable: the default ``backend`` of the tick (:mod:`harpy_control.backend`)."""

MPC = CompiledTwin("harpy_control.flight._harpy_mpc", MPC_ENV, "compiled MPC tick")
"""The tick's compiled twin (``kernel/mpc/mpc_kernel.cpp``)."""

PAPER_W_E = (5.0, 20.0)  # position, hip angle (section IV-A)
PAPER_W_U = (0.1, 0.1, 0.2)  # du_x, du_z, du_h


def _inverse_mass(M: np.ndarray) -> np.ndarray:
    """``M_dp^-1`` (4, 4) of ``M_dp`` (4, 4): :func:`_inverse_mass_rows` as an array."""
    return np.array(_inverse_mass_rows(M.tolist()))


def _inverse_mass_rows(M: list[list[float]]) -> tuple[tuple[float, ...], ...]:
    """``M_dp^-1`` by blocks: ``M_dp = [[m I, C], [C^T, D]]`` (the translational block is the
    total mass), so the inverse needs only the 2x2 Schur complement ``S = D - C^T C / m`` (the
    rotational inertia about the moving CoM, positive definite), in scalars: a LAPACK call
    costs several times this at 4x4. ``M`` is read in its first four rows and columns (so
    the rows of the model's table ``[M | h_0 | h_1 | h_2]`` serve as they are)."""
    r0, r1, r2, r3 = M
    m, c11, c12, c21, c22 = r0[0], r0[2], r0[3], r1[2], r1[3]
    d11, d12, d22 = r2[2], r2[3], r3[3]
    s11 = d11 - (c11 * c11 + c21 * c21) / m
    s12 = d12 - (c11 * c12 + c21 * c22) / m
    s22 = d22 - (c12 * c12 + c22 * c22) / m
    det = s11 * s22 - s12 * s12
    i11, i12, i22 = s22 / det, -s12 / det, s11 / det  # S^-1
    # the off-diagonal block T = -C S^-1 / m, then the translational one (I - T C^T) / m
    t11, t12 = -(c11 * i11 + c12 * i12) / m, -(c11 * i12 + c12 * i22) / m
    t21, t22 = -(c21 * i11 + c22 * i12) / m, -(c21 * i12 + c22 * i22) / m
    l11 = (1.0 - (c11 * t11 + c12 * t12)) / m
    l12 = -(c11 * t21 + c12 * t22) / m
    l22 = (1.0 - (c21 * t21 + c22 * t22)) / m
    return ((l11, l12, t11, t12), (l12, l22, t21, t22), (t11, t21, i11, i12),
            (t12, t22, i12, i22))  # fmt: skip


@dataclass(frozen=True)
class MPCResult:
    """One MPC tick.

    Attributes:
        u: Input to apply now, ``[u_x, u_z, u_h]`` [N, N, N m].
        plan: The planned inputs over the horizon, (N, 3).
        status: ``"solved"``, or why the shifted previous plan was used.
        solve_us: Time of the QP update and solve [us].
        tick_us: Time of the whole tick (linearisation, condensing, solve) [us].
        late: The solve took longer than the deadline (its plan is applied all the same).
        hot: The hot start solved it: the warm start's active set gave the minimiser, and
            the solver was not called (:class:`FlightMPC`'s ``hot_start``).
    """

    u: np.ndarray
    plan: np.ndarray
    status: str
    solve_us: float
    tick_us: float
    late: bool = False
    hot: bool = False


class FlightMPC:
    """Linear-time-varying MPC of the two-body pendulum.

    Args:
        model: The two-body pendulum (from the URDF).
        horizon: ``N`` (paper: 10).
        dt: MPC step (paper: 0.01 s).
        w_e: The paper's ``W_e``: weights of the position and hip-angle errors.
        w_extra: Weights of ``[theta - theta_h, c'_x, c'_z, phi', theta']`` errors (ours).
        w_u: Weights of ``[du_x, du_z, du_h]``.
        scale: Factor on ``w_e`` and ``w_extra`` (the paper's absolute scale is lost with
            its time-step normalisation; ``1e3`` makes 1 cm cost what 0.3 N of change does).
        u_max: Bounds ``|u| <= u_max`` [N, N, N m].
        q_c: Landing lean of the legs' CoM line [rad] (paper: 23 deg).
        terminal: Add the Riccati terminal cost.
        deadline_us: A solve slower than this is flagged late [us] (and still applied).
        max_iter: The solver's iteration budget per solve; a solve that spends it applies
            the shifted previous plan (warm-started ProxQP solves take a handful).
        solver: The QP solver, by its ``qpsolvers`` name (:mod:`harpy_control.flight.qp_solvers`).
        backend: The tick with ``"proxqp"``: ``"python"``, ``"compiled"`` (C++, :data:`MPC`)
            or ``"auto"`` (compiled where it loads); ``None`` reads ``$HARPY_MPC``
            (:mod:`harpy_control.backend`). Other solvers always run the Python tick.
        hot_start: Before calling the solver, hold the bounds the warm start (the shifted
            previous plan) sits on and solve for the rest
            (:func:`~harpy_control.flight.qp_solvers.polish_box_qp`); where that point meets the
            KKT conditions it is the QP's minimiser (``H`` is positive definite: the only
            one), and the solver is not called. The solver runs when the active set changes
            (and at a flight's first tick, from a plan of zeros, unless that is already
            right). Off: the solver solves every QP.

    Attributes:
        compiled: The ticks run in compiled code.

    Raises:
        ValueError: ``horizon < 1`` or ``dt <= 0``.
        ScenarioError: ``solver`` is not an installed ``qpsolvers`` solver, or
            ``backend`` is unknown, or ``"compiled"`` where that is not built.
    """

    def __init__(
        self,
        model: TwoBodyModel,
        horizon: int = 10,
        dt: float = 0.01,
        w_e: tuple[float, float] = PAPER_W_E,
        w_extra: tuple[float, float, float, float, float] = (0.5, 1.0, 1.0, 0.1, 0.1),
        w_u: tuple[float, float, float] = PAPER_W_U,
        scale: float = 1e3,
        u_max: tuple[float, float, float] = (25.0, 75.0, 20.0),
        q_c: float = math.radians(23.0),
        terminal: bool = True,
        deadline_us: float = 5000.0,
        max_iter: int = 200,
        solver: str = DEFAULT_SOLVER,
        backend: str | None = None,
        hot_start: bool = True,
        thrust_cone: float | None = None,
        thrust_axis_pitch: float = 0.0,
    ) -> None:
        if horizon < 1 or dt <= 0.0:
            raise ValueError(f"the MPC needs horizon >= 1 and dt > 0, got {horizon}, {dt}")
        self.model = model
        self.N = int(horizon)
        self.dt = float(dt)
        wp, wq = w_e
        wth, wvx, wvz, wdphi, wdth = w_extra
        self.w = scale * np.array([wp, wp, wq, wth, wvx, wvz, wdphi, wdth], dtype=float)
        self.w_u = np.asarray(w_u, dtype=float)
        self.u_max = np.asarray(u_max, dtype=float)
        self.q_c = float(q_c)
        self.psi0 = math.atan2(-model.a2[0], -model.a2[1])  # leg CoM angle from straight down
        self.theta_h = self.hover_pitch(self.q_c)
        self.terminal = bool(terminal)
        self.deadline_us = float(deadline_us)
        self.hot_start = bool(hot_start)
        self._build_box_and_solver(solver, max_iter)
        self._build_work_arrays()
        patterns = self._build_error_basis()
        self._P = self._terminal_cost() if self.terminal else None
        self._build_error_weighting(patterns)
        self.condensing = Condensing(self.N, self.w_u)
        self._guess = np.empty(3 * self.N)
        self._H: np.ndarray | None = None
        self._g: np.ndarray | None = None
        self._build_kernel(backend, solver)
        self._build_cone(thrust_cone, thrust_axis_pitch, max_iter)
        self.reset()

    def _build_cone(self, cone: float | None, axis_pitch: float, max_iter: int) -> None:
        """The thrusters' cone as rows of the QP (``thrust_cone``, its half-angle [rad]
        about the thrusters' axis, pitched ``thrust_axis_pitch`` [rad] from the torso's z
        axis in its sagittal plane; ``None`` or pi and over: any direction, the paper's):
        the ticks then run in Python (the compiled tick and the hot start hold a box
        only), on :class:`~harpy_control.flight.qp_solvers.ConeQP`."""
        self.thrust_cone = None if cone is None or cone >= math.pi else float(cone)
        self.thrust_axis_pitch = float(axis_pitch)
        if self.thrust_cone is None:
            return
        if not 0.0 <= self.thrust_cone < 0.5 * math.pi:
            raise ValueError(f"thrust_cone = {cone!r}: a half-angle in [0, pi/2) or >= pi")
        self._kernel = self._kernel_step = None
        self._kernel_module = None
        self.compiled = False
        self.hot_start = False
        self._cone_qp = ConeQP(self._lower, self._upper, 2 * self.N, int(max_iter))

    def cone_rows(self, pitch: float) -> np.ndarray:
        """``C`` (2N, 3N) of ``C U <= 0``: every step's thrust ``(u_x, u_z)`` within the
        cone about the thrusters' axis with the torso at ``pitch`` [rad] (the axis at
        ``(sin, cos)`` of ``pitch + thrust_axis_pitch`` in world (x, z)): its part across
        the axis at most ``tan(cone)`` times its part along it, both ways."""
        assert self.thrust_cone is not None
        a = pitch + self.thrust_axis_pitch
        c, s, t = math.cos(a), math.sin(a), math.tan(self.thrust_cone)
        rows = np.zeros((2 * self.N, 3 * self.N))
        for k in range(self.N):  # across = c u_x - s u_z, along = s u_x + c u_z
            rows[2 * k, 3 * k : 3 * k + 2] = (c - t * s, -s - t * c)
            rows[2 * k + 1, 3 * k : 3 * k + 2] = (-c - t * s, s - t * c)
        return rows

    def _build_box_and_solver(self, solver: str, max_iter: int) -> None:
        """The QP's box ``|U| <= u_max`` over the horizon, and its solver."""
        N = self.N
        self._lower = np.tile(-self.u_max, N)
        self._upper = np.tile(self.u_max, N)
        self.solver = make_qp_solver(str(solver), self._lower, self._upper, int(max_iter))

    def _build_work_arrays(self) -> None:
        """The linearisation's arrays (:meth:`_affine_model`), allocated once."""
        # work arrays of each tick, their fixed entries set once (see _affine_model)
        self._Z = np.zeros((9, 12))
        self._Z[:4, 4:8] = np.eye(4)  # d position / dt = rate
        self._R = np.zeros((4, 12))
        self._R[:3, 9:] = np.eye(3)  # B_dp
        self._I9 = np.eye(9, 12)  # the identity on z, padded to [A~ | B~]
        self._dtI9 = self.dt * np.eye(9)
        self._K = np.empty((9, 9))
        self._F = np.empty((9, 12))

    def _build_error_basis(self) -> np.ndarray:
        """The fixed patterns of :meth:`error_map` (7, 8, 9), returned, and
        ``_error_basis``, the same as (7, 72) (see :meth:`_error_terms`)."""
        # [E | e0] (see error_map) = sum_i s_i patterns_i over the terms s of _error_terms:
        # the entries that do not move, then where the CoM Jacobian's l_x, t_x, l_z, t_z (on
        # the positions and on the rates) and the offset e0 go
        patterns = np.zeros((7, 8, 9))
        patterns[0, [0, 1, 4, 5, 3, 7], [0, 1, 4, 5, 3, 7]] = 1.0
        patterns[0, [2, 2, 6, 6], [2, 3, 6, 7]] = -1.0  # phi = -(q + theta + psi0)
        patterns[0, 2, 8] = -self.psi0
        for i, (row, col) in enumerate(((0, 2), (0, 3), (1, 2), (1, 3)), start=1):
            patterns[i, [row, row + 4], [col, col + 4]] = 1.0
        patterns[5, 0, 8] = patterns[6, 1, 8] = 1.0
        self._error_basis = patterns.reshape(7, 72)
        return patterns

    def _build_error_weighting(self, patterns: np.ndarray) -> None:
        """The error cost's square roots (``_sqrt_w``, ``_LT``) and the error patterns
        weighted by them (``_weighted_error_basis``), from the ``patterns`` of
        :meth:`_build_error_basis` and the terminal cost ``_P``."""
        # The error cost as a sum of squares: e_k^T W e_k = |W^1/2 e_k|^2, and at the
        # horizon's end e_N^T (W + P_e) e_N = |L^T e_N|^2 for any L L^T = W + P_e (from its
        # eigenvectors, which also factor the semi-definite weights of a cost without some
        # rows), so that H = G^T G for the weighted rows G of Gam: one product, no
        # per-row weighting. ``Ew`` stacks both weightings of the error, (16, 8).
        self._sqrt_w = np.sqrt(self.w)
        W_N = np.diag(self.w) if self._P is None else np.diag(self.w) + self._P
        lam, V = np.linalg.eigh(0.5 * (W_N + W_N.T))
        self._LT = np.sqrt(np.maximum(lam, 0.0))[:, None] * V.T
        Ew = np.vstack((np.diag(self._sqrt_w), self._LT))
        # (Ew [E | e0])^T, (9, 16), as s @ this: the projection of step in one product
        self._weighted_error_basis = (Ew @ patterns).transpose(0, 2, 1).reshape(7, 144)

    def _build_kernel(self, backend: str | None, solver: str) -> None:
        """The compiled tick where ``backend`` chooses it and the solver is ProxQP
        (:data:`MPC`), else none: the ticks run in Python."""
        module = MPC.load(backend)
        if solver != DEFAULT_SOLVER:
            module = None  # the compiled tick is ProxQP's
        self._kernel_module = module
        self._kernel = None if module is None else self._compiled(module)
        # the kernel's step as a builtin bound to it, tick(x, u_prev, reference): the tick's
        # call without nanobind's dispatch
        self._kernel_step = None if self._kernel is None else self._kernel.bound_step()
        if self._kernel is not None:
            self._kernel.set_hot_start(self.hot_start)
        self._kernel_ticked = False
        self.compiled = self._kernel is not None

    def _compiled(self, module: Any) -> Any:
        """The compiled tick (``kernel/mpc/mpc_kernel.cpp``), handed this MPC's numbers once: the
        two-body table's basis and levers, the error patterns and both weightings, the input
        changes' cost, the box and the ProxQP solver's settings."""
        tb = self.model
        lever = np.array([tb.m1, tb.m2, *tb.a1, *tb.hip, *tb.a2], dtype=float)
        hessian, gradient = self.condensing.input_change_cost
        settings = self.solver.qp.settings  # type: ignore[attr-defined]
        return module.MPCKernel(
            self.N, self.dt, self.q_c, self.theta_h, tb.gravity,
            np.ascontiguousarray(tb.mass_bias_basis), lever, self._error_basis, self._sqrt_w,
            np.ascontiguousarray(self._LT), np.ascontiguousarray(hessian),
            np.ascontiguousarray(gradient), self._lower, self._upper, settings.eps_abs,
            settings.eps_rel, settings.default_rho, settings.max_iter,
        )  # fmt: skip

    @property
    def kernel(self) -> Any:
        """The compiled tick (``harpy_control.flight._harpy_mpc.MPCKernel``: ``linearise``,
        ``error_map``, ``targets``, ``condense`` for checks against this class's methods), or
        ``None`` where the ticks run in Python."""
        return self._kernel

    @property
    def plan(self) -> np.ndarray:
        """The plan of the last tick (N, 3) (a failed solve's tick: the shifted previous
        one), which the next tick shifts as its warm start and its fallback."""
        return self._plan

    @plan.setter
    def plan(self, plan: np.ndarray) -> None:
        self._plan = np.asarray(plan, dtype=float).reshape(self.N, 3)
        if self._kernel is not None:
            self._kernel.set_plan(np.ascontiguousarray(self._plan))

    def reset(self) -> None:
        """Forget the previous plan (a new flight)."""
        self.plan = np.zeros((self.N, 3))
        self.solver.reset()
        if self._kernel is not None:
            self._kernel.reset()

    def hover_state(self, height: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """The balanced hover: state (legs at ``q_c``, torso at ``theta_h``, at rest) and the
        input that holds it: ``B_dp u = h_dp`` at rest (the weight, and the hip torque that
        holds the legs' lean; the pitch row of ``h_dp`` vanishes because it is balanced)."""
        x = np.zeros(8)
        x[1] = height
        x[3] = self.theta_h
        x[2] = -(self.psi0 + self.q_c) - self.theta_h
        return x, self.model.bias(x[:4], x[4:])[:3].copy()

    def _terminal_cost(self) -> np.ndarray:
        """``P_e``: the discrete Riccati solution of the linearisation at the balanced hover,
        in error coordinates (the horizon's end is near that state in every phase)."""
        x, u = self.hover_state()
        Ad, Bd, _ = self._linearise(x, u)
        E, _ = self.error_map(x)
        import scipy.linalg  # here: its import is a fifth of a run's start-up

        P = scipy.linalg.solve_discrete_are(Ad, Bd, E.T @ np.diag(self.w) @ E, np.diag(self.w_u))
        Einv = np.linalg.inv(E)
        return Einv.T @ P @ Einv

    # ------------------------------------------------------------------ model
    def hover_pitch(self, lean: float) -> float:
        """Torso pitch at which the flight posture, legs leaning ``lean``, hangs balanced:
        the CoM straight below the thrust point (the torso origin) [rad]."""
        tb = self.model

        def offset(th: float) -> float:
            return float(tb.com(np.array([0.0, 0.0, -(th + self.psi0 + lean), th]))[0])

        lo, hi = -0.5 * math.pi, 0.5 * math.pi
        if offset(lo) * offset(hi) > 0.0:
            raise ValueError(f"no torso pitch balances a leg lean of {math.degrees(lean):.1f} deg")
        for _ in range(60):  # bisection: offset is monotonic in the torso pitch
            mid = 0.5 * (lo + hi)
            if offset(lo) * offset(mid) <= 0.0:
                hi = mid
            else:
                lo = mid
        return 0.5 * (lo + hi)

    def _linearise(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Discrete ``x+ = A x + B u + c`` about ``(x, u)`` (second-order in ``dt``): the
        blocks of :meth:`_affine_model`, copied."""
        F, Bd = self._affine_model(x, u)
        return F[:8, :8].copy(), Bd.copy(), F[:8, 8].copy()

    def _affine_model(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The discrete model about ``(x, u)`` on ``z = [x; 1]``: ``z+ = F z + [Bd; 0] u``
        with ``F = [[Ad, cd], [0, 1]]`` (9, 9), and ``Bd`` (8, 3); views of work arrays,
        overwritten at the next call.

        The continuous Jacobians, exact, from the model's structure: the input enters as
        ``M^-1 B_dp``; the rates only through ``h``'s squares of the angular rates; the
        configuration through ``q`` and ``theta`` alone (the position does not enter ``M`` or
        ``h``), as ``-M^-1 (dM/dq a_0 + dh/dq)`` from the table's exact derivatives
        (:meth:`TwoBodyModel.mass_bias_jacobian`). With ``T = [M | h_0 | h_1 | h_2]`` and ``v =
        [a_0; 1; theta'^2; (theta' + q')^2]``, ``M a_0 + h = T v``, so each is one product
        ``dT v``.

        On ``z`` the linearisation is ``z' = A~ z + B~ u`` with ``A~ = [[A, c~], [0, 0]]``,
        ``c~ = f_0 - A x - B u``; its acceleration rows ``[K | c~ | M^-1 B_dp]`` are one
        product of ``M^-1``, and ``I + dt A~ + dt^2/2 A~^2`` (the same ``cd = dt c~ + dt^2/2 A
        c~`` as discretising ``A``, ``B`` and ``f_0``) is ``I + (dt I + dt^2/2 A~) [A~ | B~]``,
        one product."""
        _, _, q, th, _, _, dq, dth = x.tolist()
        table = self.model.mass_bias_jacobian(q, th)  # T, dT/dq, dT/dtheta
        T0 = table[0].tolist()
        Minv = _inverse_mass_rows(T0)
        w1, w2 = dth * dth, (dth + dq) ** 2
        rl, rt = 2.0 * (dth + dq), 2.0 * dth  # d w2 / d(q', theta'), d w1 / d theta'
        h = [r[4] + w1 * r[5] + w2 * r[6] for r in T0]
        u0, u1, u2 = u.tolist()
        b = (u0 - h[0], u1 - h[1], u2 - h[2], -h[3])  # B_dp u - h
        a0 = [r[0] * b[0] + r[1] * b[1] + r[2] * b[2] + r[3] * b[3] for r in Minv]
        d_q, d_th = np.dot(table[1:], np.array((*a0, 1.0, w1, w2))).tolist()  # d (M a_0 + h)
        # acceleration rows before M^-1: [0, 0, R_q, R_theta, 0, 0, R_q', R_theta' | c~], the
        # derivatives of B_dp u - h - M a_0, and c~ = -h - R x (B_dp u cancels)
        rows = []
        for i in range(4):
            r_dq, r_dth = -rl * T0[i][6], -(rt * T0[i][5] + rl * T0[i][6])
            r_q, r_th = -d_q[i], -d_th[i]
            c = -h[i] - r_q * q - r_th * th - r_dq * dq - r_dth * dth
            rows.append((0.0, 0.0, r_q, r_th, 0.0, 0.0, r_dq, r_dth, c))
        R = self._R
        R[:, :9] = rows
        Z = self._Z  # [A~ | B~]
        np.dot(np.array(Minv), R, out=Z[4:8])  # (np.dot: less overhead than matmul)
        K = np.multiply(Z[:, :9], 0.5 * self.dt * self.dt, out=self._K)
        K += self._dtI9
        F = np.dot(K, Z, out=self._F)  # [dt A~ + dt^2/2 A~^2 | dt B~ + dt^2/2 A~ B~]
        F += self._I9
        return F[:, :9], F[:8, 9:]

    def error_map(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``e ~ E x + e0 - r`` about ``x``: the CoM rows linearised, (8, 8) and (8,)."""
        Ee = (self._error_terms(x) @ self._error_basis).reshape(8, 9)
        return Ee[:, :8], Ee[:, 8]

    def _error_terms(self, x: np.ndarray) -> np.ndarray:
        """``s = (1, l_x, t_x, l_z, t_z, e0_x, e0_z)``: the entries of :meth:`error_map` that
        move with ``x`` (the CoM Jacobian ``[[1, 0, l_x, t_x], [0, 1, l_z, t_z]]`` and ``e0 =
        c - J x``, :meth:`TwoBodyModel.com_lever`), which it places by one product with fixed
        patterns (see __init__)."""
        _, _, q, th = x[:4].tolist()
        dx, dz, lx, lz, tx, tz = self.model.com_lever(q, th)
        return np.array((1.0, lx, tx, lz, tz, dx - lx * q - tx * th, dz - lz * q - tz * th))

    def tilt(self, a_ref: np.ndarray) -> np.ndarray:
        """Rigid tilt of the hanging posture that puts the thrust line through the CoM
        while the CoM accelerates at ``a_ref`` (..., 2) [rad] (positive: nose down, legs
        back)."""
        a_ref = np.asarray(a_ref, dtype=float)
        return np.arctan2(a_ref[..., 0], self.model.gravity + a_ref[..., 1])

    def targets(
        self, c_ref: np.ndarray, v_ref: np.ndarray, a_ref: np.ndarray | None = None
    ) -> np.ndarray:
        """Target error-space state per horizon step, (N, 8): the CoM reference, and the
        attitude of the balanced posture tilted by the reference's acceleration."""
        n = len(c_ref)
        out = np.empty((n, 8))
        out[:, 0:2] = c_ref
        out[:, 2] = self.q_c
        out[:, 3] = self.theta_h
        out[:, 4:6] = v_ref
        if a_ref is None:
            out[:, 6:] = 0.0
        else:
            d = self.tilt(a_ref)
            out[:, 2] -= d
            out[:, 3] += d
            out[:-1, 7] = np.diff(d) / self.dt  # the last tilt is held past the horizon
            out[-1, 7] = 0.0
            out[:, 6] = -out[:, 7]
        return out

    # ------------------------------------------------------------------ tick
    def step(
        self,
        x: np.ndarray,
        u_prev: np.ndarray,
        reference: Callable[[int], tuple[np.ndarray, ...]] | tuple[np.ndarray, ...],
    ) -> MPCResult:
        """Plan from state ``x = [q_dp, q_dp']`` with the last applied input ``u_prev``.

        Args:
            reference: The CoM reference over the horizon, ``k = 1..N``: positions [m],
                rates [m/s] and, optionally, accelerations [m/s^2] as (N, 2) arrays
                (e.g. :meth:`~harpy_control.flight.jump_planner.FlightReference.horizon`),
                or a callable ``k -> (c, c'[, c''])``.
                With the accelerations, the attitude targets lean with them (:meth:`tilt`);
                the paper's ballistic phase has none in x.
        """
        start = time.perf_counter()
        if callable(reference):
            rows = [reference(k) for k in range(1, self.N + 1)]
            reference = tuple(np.array([r[i] for r in rows]) for i in range(len(rows[0])))
        if self._kernel is not None:
            return self._compiled_step(start, x, u_prev, reference)
        F, Bd = self._affine_model(x, u_prev)
        goal = self.targets(*reference)
        last = np.dot(self._LT, goal[-1])  # the terminal weighting on the last step
        goal *= self._sqrt_w
        goal[-1] = last
        weighted_error_map = np.dot(self._error_terms(x), self._weighted_error_basis).reshape(9, 16)
        G = self.condensing.weighted_rows(F, Bd, x, weighted_error_map, goal)
        H, g = self.condensing.qp(G, u_prev)
        self._H, self._g = H, g
        plan = self.plan
        guess = self._guess  # the shifted previous plan
        guess[:-3] = plan.ravel()[3:]
        guess[-3:] = plan[-1]
        t_solve = time.perf_counter()
        exact = None
        if self.hot_start:
            exact = polish_box_qp(H, g, self._lower, self._upper, guess)
        hot = exact is not None
        if hot:
            solution = QPSolution(exact, "solved")
        elif self.thrust_cone is not None:  # the torso's pitch now, over the horizon
            solution = self._cone_qp.solve(H, g, self.cone_rows(float(x[3])), guess)
        else:
            solution = self.solver.solve(H, g, guess)
        solve_us = (time.perf_counter() - t_solve) * 1e6
        if solution.x is not None:
            plan = solution.x.reshape(self.N, 3)
        else:
            plan = guess.reshape(self.N, 3).copy()
        plan.setflags(write=False)  # shared with the result, never changed in place
        self._plan = plan
        tick_us = (time.perf_counter() - start) * 1e6
        late = solve_us > self.deadline_us
        return MPCResult(plan[0].copy(), plan, solution.status, solve_us, tick_us, late, hot)

    def _compiled_step(
        self, start: float, x: np.ndarray, u_prev: np.ndarray, reference: tuple[Any, ...]
    ) -> MPCResult:
        """:meth:`step` in compiled code: the whole tick in one call, which writes the plan
        (the solution, or the shifted previous plan when the solve fails), keeps it for the
        next tick's warm start, and reports the solver's status and the update + solve time.
        The tick's few Python operations are what it costs beyond the C++ (each is slow on
        the cold caches that the simulation between two ticks leaves)."""
        try:
            plan, u, ok, code, solve_us, hot = self._kernel_step(x, u_prev, reference)  # type: ignore[misc]
        except TypeError:  # not float arrays (lists, tuples, integers): as arrays, once more
            f = np.ascontiguousarray
            arrays = tuple(None if r is None else f(r, dtype=float) for r in reference)
            plan, u, ok, code, solve_us, hot = self._kernel_step(  # type: ignore[misc]
                f(x, dtype=float), f(u_prev, dtype=float), arrays
            )
        self._plan = plan  # read-only, as the Python tick's
        self._kernel_ticked = True
        status = "solved" if ok else f"failed ({self._kernel_module.status_name(code)})"  # type: ignore[union-attr]
        tick_us = (time.perf_counter() - start) * 1e6
        late = solve_us > self.deadline_us
        return MPCResult(u, plan, status, solve_us, tick_us, late, hot)

    def qp_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """The last QP's ``H`` and ``g`` (for checks against other solvers); the MPC's work
        arrays, overwritten at the next tick (copy them to keep them).

        Raises:
            RuntimeError: No tick has run yet.
        """
        if self._kernel is not None and self._kernel_ticked:
            H, g = self._kernel.qp_matrices()
            return H, g
        if self._H is None or self._g is None:
            raise RuntimeError("FlightMPC.qp_matrices: no tick has run yet")
        return self._H, self._g

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The QP's box ``lb <= U <= ub``."""
        return self._lower, self._upper
