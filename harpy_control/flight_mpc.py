"""MPC of the ballistic flight on the two-body pendulum, solved by ProxQP (section III-C).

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
``tests/test_flight_mpc.py`` and the note of issue 6):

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
  (:class:`JumpReference`) accelerate and brake.

The QP is built once (dense ProxQP, box constraints, Hessian scaled to unit magnitude)
and each tick only updated and re-solved, warm-started from the shifted previous
solution. A failed solve (ProxQP's status, or its iteration budget spent) applies the
shifted previous solution and says so in the result. The budget is a count of iterations,
not a time, so a run's plans do not depend on how busy the machine is; a solve slower than
its deadline is applied all the same and flagged ``late``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import proxsuite
import scipy.linalg

from harpy_control.profiles import smoothstep
from harpy_control.two_body_model import TwoBodyModel

__all__ = [
    "BallisticReference",
    "JumpReference",
    "MPCResult",
    "FlightMPC",
    "PAPER_W_E",
    "PAPER_W_U",
]

PAPER_W_E = (5.0, 20.0)  # position, hip angle (section IV-A)
PAPER_W_U = (0.1, 0.1, 0.2)  # du_x, du_z, du_h
_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED


@dataclass(frozen=True)
class BallisticReference:
    """``p_ref^{k+1} = p_ref^k + dt [a, b sin(2 pi t / T)]`` from ``start`` at ``t = 0``.

    Attributes:
        start: CoM position at take-off, world (x, z) [m].
        a: Forward speed [m/s].
        b: Vertical speed amplitude [m/s].
        period: ``T`` [s] (the paper: 1.5 s, two gait cycles).
    """

    start: tuple[float, float]
    a: float
    b: float
    period: float = 1.5

    def position(self, t: float) -> np.ndarray:
        """The reference at flight time ``t`` (the integral of its rate) [m]."""
        w = 2.0 * math.pi / self.period
        return np.array(
            [self.start[0] + self.a * t, self.start[1] + self.b * (1.0 - math.cos(w * t)) / w]
        )

    def velocity(self, t: float) -> np.ndarray:
        """The reference's rate at flight time ``t`` [m/s]."""
        return np.array([self.a, self.b * math.sin(2.0 * math.pi * t / self.period)])

    def horizon(self, t: float, dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Positions and rates at ``t + k dt``, ``k = 1..n``, (n, 2) each."""
        ts = t + dt * np.arange(1, n + 1)
        w = 2.0 * math.pi / self.period
        pos = np.column_stack(
            (self.start[0] + self.a * ts, self.start[1] + self.b * (1.0 - np.cos(w * ts)) / w)
        )
        vel = np.column_stack((np.full(n, self.a), self.b * np.sin(w * ts)))
        return pos, vel

    def apex(self) -> float:
        """Height of the apex above the start [m]."""
        return self.b * self.period / math.pi


@dataclass(frozen=True)
class JumpReference:
    """The CoM reference of a whole jump: take-off, the paper's ballistic phase, landing.

    * take-off (``t_takeoff``): from rest at ``start``, the CoM rises by ``rise`` and
      accelerates smoothly to the forward speed ``a`` (the ballistic phase starts at speed;
      from rest, its step in velocity cannot be tracked in the air without the thrust,
      which acts above the CoM, spinning the robot);
    * ballistic (``period``): :class:`BallisticReference` from where take-off ended;
    * landing (``t_landing``): the forward speed brakes smoothly to zero while the CoM
      sinks by ``rise + sink``, ``sink`` below the take-off height, so the feet meet the
      ground while braking (which tilts the hanging robot legs-forward).

    Attributes:
        start: CoM at the start of take-off, world (x, z) [m].
        a, b, period: The ballistic phase's parameters (paper: 0.9, 0.8, 1.5).
        t_takeoff, rise, t_landing, sink: The added phases [s, m].
    """

    start: tuple[float, float]
    a: float
    b: float
    period: float = 1.5
    t_takeoff: float = 0.6
    rise: float = 0.05
    t_landing: float = 0.6
    sink: float = 0.05

    def __post_init__(self) -> None:
        for name in ("period", "t_takeoff", "t_landing"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"JumpReference.{name} must be positive")

    @property
    def ballistic(self) -> BallisticReference:
        x0 = self.start[0] + 0.5 * self.a * self.t_takeoff
        return BallisticReference((x0, self.start[1] + self.rise), self.a, self.b, self.period)

    @property
    def duration(self) -> float:
        return self.t_takeoff + self.period + self.t_landing

    def phase(self, t: float) -> str:
        """``"takeoff"``, ``"ballistic"``, ``"landing"`` or ``"done"`` at time ``t``."""
        if t < self.t_takeoff:
            return "takeoff"
        if t < self.t_takeoff + self.period:
            return "ballistic"
        return "landing" if t < self.duration else "done"

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CoM position [m], velocity [m/s] and acceleration [m/s^2] at time ``t``."""
        x, z, vx, vz, ax, az = self.state_tuple(t)
        return np.array((x, z)), np.array((vx, vz)), np.array((ax, az))

    def horizon(self, t: float, dt: float, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference at ``t + k dt``, ``k = 1..n``: positions, velocities and
        accelerations, (n, 2) each (an MPC's horizon in one call)."""
        rows = np.array([self.state_tuple(t + k * dt) for k in range(1, n + 1)])
        return rows[:, 0:2], rows[:, 2:4], rows[:, 4:6]

    def state_tuple(self, t: float) -> tuple[float, float, float, float, float, float]:
        """:meth:`state` as ``(x, z, x', z', x'', z'')`` scalars."""
        a, x0, z0 = self.a, self.start[0], self.start[1]
        if t < self.t_takeoff:
            T = self.t_takeoff
            F, f, df, ddf = smoothstep(max(t, 0.0) / T)
            rise = self.rise
            return (x0 + a * T * F, z0 + rise * f, a * f, rise * df / T, a * df / T,
                    rise * ddf / T**2)  # fmt: skip
        tb = t - self.t_takeoff
        xb, zb = x0 + 0.5 * a * self.t_takeoff, z0 + self.rise  # where the ballistic starts
        w = 2.0 * math.pi / self.period
        if tb < self.period:
            c, s = math.cos(w * tb), math.sin(w * tb)
            b = self.b
            return xb + a * tb, zb + b * (1.0 - c) / w, a, b * s, 0.0, b * w * c
        T = self.t_landing
        end_x = xb + a * self.period
        end_z = zb + self.b * (1.0 - math.cos(w * self.period)) / w
        drop = self.rise + self.sink
        u = min(max((tb - self.period) / T, 0.0), 1.0)
        F, f, df, ddf = smoothstep(u)
        return (end_x + a * T * (u - F), end_z - drop * f, a * (1.0 - f), -drop * df / T,
                -a * df / T, -drop * ddf / T**2)  # fmt: skip


def _inverse_mass(M: np.ndarray) -> np.ndarray:
    """``M_dp^-1`` by blocks: ``M_dp = [[m I, C], [C^T, D]]`` (the translational block is the
    total mass), so the inverse needs only the 2x2 Schur complement ``S = D - C^T C / m`` (the
    rotational inertia about the moving CoM, positive definite), in scalars: a LAPACK call
    costs several times this at 4x4."""
    (m, _, c11, c12), (_, _, c21, c22), (_, _, d11, d12), (_, _, _, d22) = M.tolist()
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
    return np.array(((l11, l12, t11, t12), (l12, l22, t21, t22), (t11, t21, i11, i12),
                     (t12, t22, i12, i22)))  # fmt: skip


def _toeplitz_gather(N: int) -> np.ndarray:
    """Indices of the weighted ``[Gam | rhs]`` (8N, 3N + 1) of :meth:`FlightMPC.step` in its
    projections of ``S_i^T = [A^i B | z_i]^T`` on both error weightings, (4 (N + 1), 16),
    flattened with one zero appended for the blocks above the diagonal: block ``(k, j)`` of
    ``Gam`` is ``Ew E A^(k-j) B`` and ``rhs_k`` is ``Ew e(z_k+1)``, in the terminal weighting
    (rows 8:16) in the last block row. One gather builds the whole lower block-Toeplitz
    matrix."""
    n = 3 * N
    k, e, j, m = np.meshgrid(np.arange(N), np.arange(8), np.arange(N), np.arange(3),
                             indexing="ij")  # fmt: skip
    rows = e + 8 * (k == N - 1)
    gather = np.empty((N, 8, n + 1), dtype=np.intp)
    blocks = np.where(k >= j, (4 * (k - j) + m) * 16 + rows, 4 * (N + 1) * 16)
    gather[:, :, :n] = blocks.reshape(N, 8, n)
    gather[:, :, n] = (4 * (k[..., 0, 0] + 1) + 3) * 16 + rows[..., 0, 0]
    return gather.reshape(8 * N, n + 1)


def _doubling(stack: np.ndarray, N: int) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """The products that fill ``S_1 .. S_N`` (``S_i = F^i S_0``, transposed in rows ``4i ..
    4i + 3`` of ``stack``) from ``S_0`` by doubling, as ``(source, destination, square)``
    views: with ``P = F^p``, ``S_f .. S_f+t-1 = P (S_f-p .. S_f-p+t-1)`` for up to ``p``
    blocks in one product, and ``P`` squared once ``f = 2p`` blocks are filled and more than
    ``p`` remain. For N = 10: 4 products and 2 squarings where one product a block takes 10,
    each costing more in call overhead than in arithmetic."""
    steps = []
    filled, p = 1, 1
    while filled <= N:
        take = min(p, N + 1 - filled)
        source = stack[4 * (filled - p) : 4 * (filled - p + take)]
        destination = stack[4 * filled : 4 * (filled + take)]
        filled += take
        square = filled == 2 * p and N + 1 - filled > p
        steps.append((source, destination, square))
        p *= 2 if square else 1
    return steps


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
    """

    u: np.ndarray
    plan: np.ndarray
    status: str
    solve_us: float
    tick_us: float
    late: bool = False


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
        max_iter: ProxQP's iteration budget per solve; a solve that spends it applies the
            shifted previous plan (warm-started solves take a handful).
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
        # work arrays of each tick, their fixed entries set once (see _affine_model)
        self._Z = np.zeros((9, 12))
        self._Z[:4, 4:8] = np.eye(4)  # d position / dt = rate
        self._R = np.zeros((4, 12))
        self._R[:3, 9:] = np.eye(3)  # B_dp
        self._I9 = np.eye(9, 12)  # the identity on z, padded to [A~ | B~]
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
        self._P = self._terminal_cost() if self.terminal else None
        N, n = self.N, 3 * self.N
        self.qp = proxsuite.proxqp.dense.QP(n, 0, 0, True)  # box constraints only
        self.qp.settings.eps_abs = 1e-12  # H is scaled to unit size: 1e-12 gives 1e-7 in U
        # H is positive definite (smallest eigenvalue ~5e-5 at unit scale for N = 10), so
        # ProxQP's proximal term needs no 1e-6 (its default): each outer iteration shrinks
        # the warm start's error by ~rho / (lambda_min + rho), and 1e-9 takes 2 iterations
        # where 1e-6 takes 5, to a solution closer to an active-set solver's (quadprog:
        # 1e-9 against 3e-8 over a flight, N = 10)
        self.qp.settings.default_rho = 1e-9
        self.qp.settings.max_iter = int(max_iter)
        self._lower = np.tile(-self.u_max, N)
        self._upper = np.tile(self.u_max, N)
        # du = D U - d0: differences of consecutive inputs
        D = np.eye(n)
        D[3:, :-3] -= np.eye(n - 3)
        self._DWD2 = 2.0 * (D.T @ np.diag(np.tile(self.w_u, N)) @ D)  # H is summed twice
        self._DW0 = (D.T @ np.diag(np.tile(self.w_u, N)))[:, :3]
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
        self._gather = _toeplitz_gather(N)
        self._stack = np.zeros((4 * (N + 1), 9))  # see step
        self._stack[3, 8] = 1.0
        self._doubling = _doubling(self._stack, N)
        self._projected = np.zeros(4 * (N + 1) * 16 + 1)  # the last entry stays zero
        self._projected_rows = self._projected[:-1].reshape(4 * (N + 1), 16)
        self.reset()

    def reset(self) -> None:
        """Forget the previous plan (a new flight)."""
        self._initialised = False
        self.plan = np.zeros((self.N, 3))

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
        blocks of :meth:`_affine_model`."""
        F, Bd = self._affine_model(x, u)
        return F[:8, :8], Bd, F[:8, 8]

    def _affine_model(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The discrete model about ``(x, u)`` on ``z = [x; 1]``: ``z+ = F z + [Bd; 0] u``
        with ``F = [[Ad, cd], [0, 1]]`` (9, 9), and ``Bd`` (8, 3).

        The continuous Jacobians are taken from the model's structure: the input enters as
        ``M^-1 B_dp`` (exact), the rates only through ``h``'s squares of the angular rates
        (exact), and the configuration through ``q`` and ``theta`` alone (the position does
        not enter ``M`` or ``h``): two forward differences of ``M`` and ``h``, mapped by the
        one inverse of ``M``.

        Written for few array operations (each costs more than its arithmetic): with
        ``T = [M | h_0 | h_1 | h_2]`` and ``v = [a_0; 1; theta'^2; (theta' + q')^2]``, ``M a_0
        + h = T v``, so each difference of ``B_dp u - h - M a_0`` is one product ``-(T_c -
        T_0) v`` (the model differences ``T`` without cancellation). On ``z`` the
        linearisation is ``z' = A~ z + B~ u`` with ``A~ = [[A, c~], [0, 0]]``, ``c~ = f_0 -
        A x - B u``; its acceleration rows ``[K | c~ | M^-1 B_dp]`` are one product of
        ``M^-1``, and ``I + dt A~ + dt^2/2 A~^2`` (the same ``cd = dt c~ + dt^2/2 A c~`` as
        discretising ``A``, ``B`` and ``f_0``) is one product ``A~ [A~ | B~]``."""
        eps = 1e-7
        _, _, qh, th, _, _, dq, dth = x.tolist()
        T = self.model.mass_bias_table(qh, th, ((eps, 0.0), (0.0, eps)))  # T, T_q - T, T_th - T
        Minv = _inverse_mass(T[0, :, :4])
        # -[h | d h / d q' | d h / d theta'], exact from the squares of the rates
        w1, w2 = dth * dth, (dth + dq) ** 2
        rl, rt = 2.0 * (dth + dq), 2.0 * dth
        hr = T[0, :, 4:] @ np.array(((-1.0, 0.0, 0.0), (-w1, 0.0, -rt), (-w2, -rl, -rl)))
        b = hr[:, 0].copy()  # B_dp u - h
        b[:3] += u
        v = np.array((0.0, 0.0, 0.0, 0.0, 1.0, w1, w2))
        np.matmul(Minv, b, out=v[:4])  # a_0
        R = self._R  # acceleration rows before M^-1: [R_q, R_v | c~ | B_dp]
        R[:, 2:4] = (T[1:] @ (v * (-1.0 / eps))).T  # d (B_dp u - h - M a) / d (q, theta)
        R[:, 6:8] = hr[:, 1:]
        R[:, 8] = hr[:, 0] - R[:, :8] @ x  # c~ = M^-1 (B_dp u - h - R x - B_dp u)
        Z = self._Z  # [A~ | B~]
        np.matmul(Minv, R, out=Z[4:8])
        dt = self.dt
        F = Z[:, :9] @ Z  # [I + dt A~ + dt^2/2 A~^2 | dt B~ + dt^2/2 A~ B~]
        F *= 0.5 * dt * dt
        F += dt * Z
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
                (e.g. :meth:`JumpReference.horizon`), or a callable ``k -> (c, c'[, c''])``.
                With the accelerations, the attitude targets lean with them (:meth:`tilt`);
                the paper's ballistic phase has none in x.
        """
        start = time.perf_counter()
        N, n = self.N, 3 * self.N
        F, Bd = self._affine_model(x, u_prev)
        if callable(reference):
            rows = [reference(k) for k in range(1, N + 1)]
            reference = tuple(np.array([r[i] for r in rows]) for i in range(len(rows[0])))
        goal = self.targets(*reference)
        # condensed prediction: e_k = Gam_k U + rhs_k, Gam lower block-Toeplitz in E A^i B.
        # S_i = F^i [[Bd, x], [0, 1]] = [A^i B | z_i] (z = [x; 1]), stored transposed, by
        # doubling (_doubling); then projected by both error weightings at once and
        # gathered into the weighted [Gam | rhs] (_toeplitz_gather)
        stack = self._stack  # (4 (N + 1), 9): S_i^T in rows 4i .. 4i + 3
        stack[:3, :8] = Bd.T
        stack[3, :8] = x
        power = F.T
        for src, dst, square in self._doubling:
            np.matmul(src, power, out=dst)
            if square:
                power = power @ power
        weighted_error_map = (self._error_terms(x) @ self._weighted_error_basis).reshape(9, 16)
        np.matmul(stack, weighted_error_map, out=self._projected_rows)
        G = self._projected.take(self._gather)
        goal_w = goal * self._sqrt_w
        goal_w[-1] = self._LT @ goal[-1]
        G[:, n] -= goal_w.ravel()
        Hg = G[:, :n].T @ G  # [Gam^T W Gam | Gam^T W rhs], the terminal cost included
        H = Hg[:, :n] + Hg[:, :n].T  # twice H, exactly symmetric
        H += self._DWD2
        # unit scale: H is positive semi-definite, so its largest entry is on its diagonal
        norm = 1.0 / max(1.0, 0.5 * max(H.diagonal().tolist()))
        H *= 0.5 * norm
        g = Hg[:, n] - self._DW0 @ u_prev
        g *= norm
        guess = np.concatenate((self.plan.ravel()[3:], self.plan[-1]))  # shifted previous plan
        t_solve = time.perf_counter()
        self._H, self._g = H, g  # ProxQP may keep views: keep the arrays alive
        if not self._initialised:
            self.qp.init(H, g, None, None, None, None, None, self._lower, self._upper)
            self._initialised = True
        else:
            self.qp.update(H, g)
        self.qp.solve(guess, None, None)
        solve_us = (time.perf_counter() - t_solve) * 1e6
        results = self.qp.results
        U = results.x
        # a solved U is in the box, so its squared norm is finite iff all its entries are
        ok = results.info.status == _SOLVED and math.isfinite(float(U @ U))
        if ok:
            self.plan = U.reshape(N, 3).copy()
            status = "solved"
        else:
            self.plan = guess.reshape(N, 3)
            status = f"failed ({results.info.status})"
        tick_us = (time.perf_counter() - start) * 1e6
        late = solve_us > self.deadline_us
        return MPCResult(self.plan[0].copy(), self.plan.copy(), status, solve_us, tick_us, late)

    def qp_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """The last QP's ``H`` and ``g`` (for checks against other solvers)."""
        return self._H, self._g

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The QP's box ``lb <= U <= ub``."""
        return self._lower, self._upper
