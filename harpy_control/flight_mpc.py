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
solution. A failed solve, or one over its deadline, applies the shifted previous solution
and says so in the result.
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


@dataclass(frozen=True)
class MPCResult:
    """One MPC tick.

    Attributes:
        u: Input to apply now, ``[u_x, u_z, u_h]`` [N, N, N m].
        plan: The planned inputs over the horizon, (N, 3).
        status: ``"solved"``, or why the shifted previous plan was used.
        solve_us: Time of the QP update and solve [us].
        tick_us: Time of the whole tick (linearisation, condensing, solve) [us].
    """

    u: np.ndarray
    plan: np.ndarray
    status: str
    solve_us: float
    tick_us: float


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
        deadline_us: A solve slower than this counts as a miss [us].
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
        self._P = self._terminal_cost() if self.terminal else None
        n = 3 * self.N
        self.qp = proxsuite.proxqp.dense.QP(n, 0, 0, True)  # box constraints only
        self.qp.settings.eps_abs = 1e-12  # H is scaled to unit size: 1e-12 gives 1e-7 in U
        self._lower = np.tile(-self.u_max, self.N)
        self._upper = np.tile(self.u_max, self.N)
        # du = D U - d0: differences of consecutive inputs
        D = np.eye(n)
        D[3:, :-3] -= np.eye(n - 3)
        self._DWD = D.T @ np.diag(np.tile(self.w_u, self.N)) @ D
        self._W = np.tile(self.w, self.N)
        k, j = np.indices((self.N, self.N))
        self._toeplitz = np.where(k >= j, k - j, self.N)  # block (k, j): E A^(k-j) B
        self._DW0 = (D.T @ np.diag(np.tile(self.w_u, self.N)))[:, :3]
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
        """Discrete ``x+ = A x + B u + c`` about ``(x, u)`` (second-order in ``dt``).

        The continuous Jacobians are taken from the model's structure: the input enters as
        ``M^-1 B_dp`` (exact), the rates only through ``h``'s squares of the angular rates
        (exact), and the configuration through ``q`` and ``theta`` alone (the position does
        not enter ``M`` or ``h``): two forward differences of ``M`` and ``h``, mapped by the
        one inverse of ``M``."""
        tb = self.model
        eps = 1e-7
        qh, th, dq, dth = float(x[2]), float(x[3]), float(x[6]), float(x[7])
        w1, w2 = dth * dth, (dth + dq) ** 2
        Bu = np.array((u[0], u[1], u[2], 0.0))
        M, h0, h1, h2 = tb.mass_bias_terms(qh, th)
        Minv = np.linalg.inv(M)
        b = Bu - h0 - w1 * h1 - w2 * h2
        a0 = Minv @ b
        A = np.zeros((8, 8))
        A[:4, 4:] = np.eye(4)
        # d a / d c = M^-1 (d b / d c - (d M / d c) a), M and b differenced, for c = q, theta
        for col, (dqh, dth_) in ((2, (eps, 0.0)), (3, (0.0, eps))):
            Mc, h0c, h1c, h2c = tb.mass_bias_terms(qh + dqh, th + dth_)
            bc = Bu - h0c - w1 * h1c - w2 * h2c
            A[4:, col] = Minv @ ((bc - b) - (Mc - M) @ a0) / eps
        dh_ddq = (2.0 * (dth + dq)) * h2
        A[4:, 6] = -Minv @ dh_ddq
        A[4:, 7] = -Minv @ (2.0 * dth * h1 + dh_ddq)
        B = np.zeros((8, 3))
        B[4:] = Minv[:, :3]
        f0 = np.concatenate((x[4:], a0))
        dt = self.dt
        AB = A @ B
        Af0 = A @ f0
        Ad = np.eye(8) + dt * A + (0.5 * dt * dt) * (A @ A)
        Bd = dt * B + (0.5 * dt * dt) * AB
        cd = dt * f0 + (0.5 * dt * dt) * Af0 - Ad @ x - Bd @ u + x
        return Ad, Bd, cd

    def error_map(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``e ~ E x + e0 - r`` about ``x``: the CoM rows linearised, (8, 8) and (8,)."""
        c0, J = self.model.com_jacobian(x[:4])
        E = np.zeros((8, 8))
        E[0:2, :4] = J
        E[4:6, 4:] = J
        E[2, 2] = E[2, 3] = -1.0  # phi = -(q + theta + psi0)
        E[6, 6] = E[6, 7] = -1.0
        E[3, 3] = E[7, 7] = 1.0
        e0 = np.zeros(8)
        e0[0:2] = c0 - J @ x[:4]
        e0[2] = -self.psi0
        return E, e0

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
        if a_ref is None:
            tilts = np.zeros(n + 1)
        else:
            tilts = self.tilt(a_ref)
            tilts = np.append(tilts, tilts[-1])
        rate = np.diff(tilts) / self.dt
        d = tilts[:-1]
        out = np.empty((n, 8))
        out[:, 0:2] = c_ref
        out[:, 2] = self.q_c - d
        out[:, 3] = self.theta_h + d
        out[:, 4:6] = v_ref
        out[:, 6] = -rate
        out[:, 7] = rate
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
        N = self.N
        Ad, Bd, cd = self._linearise(x, u_prev)
        E, e0 = self.error_map(x)
        if callable(reference):
            rows = [reference(k) for k in range(1, N + 1)]
            reference = tuple(np.array([r[i] for r in rows]) for i in range(len(rows[0])))
        goal = self.targets(*reference)
        # condensed prediction: e_k = Gam_k U + rhs_k, Gam lower block-Toeplitz in
        # E A^i B (one gather from the N blocks); [A^i B | x_i] propagated together

        stack = np.empty((N + 1, 8, 4))
        stack[0, :, :3] = Bd
        stack[0, :, 3] = x
        drift = np.zeros((8, 4))
        drift[:, 3] = cd
        for i in range(N):
            stack[i + 1] = Ad @ stack[i] + drift
        projected = E @ stack  # (N + 1, 8, 4): E A^i B and E x_i
        blocks = np.zeros((N + 1, 8, 3))  # the last block stays zero: above the diagonal
        blocks[:N] = projected[:N, :, :3]
        rhs = (projected[1:, :, 3] + e0 - goal).ravel()
        Gam = blocks[self._toeplitz].transpose(0, 2, 1, 3).reshape(8 * N, 3 * N)
        GW = Gam.T * self._W
        H = GW @ Gam
        g = GW @ rhs
        if self.terminal and self._P is not None:
            GN, rN = Gam[-8:], rhs[-8:]
            H += GN.T @ self._P @ GN
            g += GN.T @ self._P @ rN
        H += self._DWD
        g -= self._DW0 @ u_prev
        H = 0.5 * (H + H.T)
        norm = 1.0 / max(1.0, float(np.abs(H).max()))
        H *= norm
        g *= norm
        guess = np.vstack((self.plan[1:], self.plan[-1:])).ravel()  # shifted previous plan
        t_solve = time.perf_counter()
        self._H, self._g = H, g  # ProxQP may keep views: keep the arrays alive
        if not self._initialised:
            self.qp.init(H, g, None, None, None, None, None, self._lower, self._upper)
            self._initialised = True
        else:
            self.qp.update(H=H, g=g)
        self.qp.solve(guess, None, None)
        solve_us = (time.perf_counter() - t_solve) * 1e6
        status = str(self.qp.results.info.status)
        ok = status.endswith("PROXQP_SOLVED") and bool(np.all(np.isfinite(self.qp.results.x)))
        if ok and solve_us <= self.deadline_us:
            self.plan = self.qp.results.x.reshape(N, 3).copy()
            status = "solved"
        else:
            self.plan = guess.reshape(N, 3)
            status = "deadline" if ok else f"failed ({status})"
        tick_us = (time.perf_counter() - start) * 1e6
        return MPCResult(self.plan[0].copy(), self.plan.copy(), status, solve_us, tick_us)

    def qp_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """The last QP's ``H`` and ``g`` (for checks against other solvers)."""
        return self._H, self._g

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The QP's box ``lb <= U <= ub``."""
        return self._lower, self._upper
