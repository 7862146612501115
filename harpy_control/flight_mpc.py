"""MPC of the ballistic flight on the two-body pendulum, solved by ProxQP (section III-C).

Each tick (100 Hz) the two-body dynamics (eq:eom_accel_dp) are linearised about the
current state and the previous input, discretised with the MPC's step, and condensed over
the horizon into a QP in the stacked inputs ``U = [u_0, ..., u_{N-1}]``:

    min  sum_{k=1}^{N} e_k^T W_e e_k + sum_{k=0}^{N-1} du_k^T W_u du_k
    s.t. |u_k| <= u_max,

with ``e = [p_B - p_B,ref, q - q_ref]``, ``du_k = u_k - u_{k-1}`` (``u_{-1}`` the input
applied last). The paper's two-entry ``W_e = diag(5, 20)`` weighs the body position (both
components by 5) and the hip angle (20). ``q_ref`` keeps the legs' CoM line leaning
``q_c`` forward of vertical whatever the torso pitch (``q_ref = -(theta + psi_0 + q_c)``,
``psi_0`` the leg CoM's angle in the thigh frame): the paper's ``q_ref = theta - q_c`` in
our sign convention, so the legs do not trail the body at landing.

The QP is built once (dense ProxQP, box constraints) and each tick only updated and
re-solved, warm-started from the shifted previous solution. A failed solve, or one over its
deadline, applies the shifted previous solution and says so in the result.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import proxsuite

from harpy_control.two_body_model import TwoBodyModel

__all__ = ["BallisticReference", "MPCResult", "FlightMPC"]


@dataclass(frozen=True)
class BallisticReference:
    """``p_B,ref^{k+1} = p_B,ref^k + dt [a, b sin(2 pi t / T)]`` from ``p_0`` at ``t = 0``.

    Attributes:
        start: Body position at take-off, world (x, z) [m].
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
        w_e: Weights of ``[p_Bx, p_Bz, q]`` errors.
        w_u: Weights of ``[du_x, du_z, du_h]``.
        u_max: Bounds ``|u| <= u_max`` [N, N, N m].
        q_c: Landing lean of the legs [rad] (paper: 23 deg).
        deadline_us: A solve slower than this counts as a miss [us].
    """

    def __init__(
        self,
        model: TwoBodyModel,
        horizon: int = 10,
        dt: float = 0.01,
        w_e: tuple[float, float, float] = (5.0, 5.0, 20.0),
        w_u: tuple[float, float, float] = (0.1, 0.1, 0.2),
        u_max: tuple[float, float, float] = (25.0, 75.0, 60.0),
        q_c: float = math.radians(23.0),
        deadline_us: float = 5000.0,
    ) -> None:
        self.model = model
        self.N = int(horizon)
        self.dt = float(dt)
        self.w_e = np.asarray(w_e, dtype=float)
        self.w_u = np.asarray(w_u, dtype=float)
        self.u_max = np.asarray(u_max, dtype=float)
        self.q_c = float(q_c)
        self.psi0 = math.atan2(-model.a2[0], -model.a2[1])  # leg CoM angle from straight down
        self.deadline_us = float(deadline_us)
        n = 3 * self.N
        self.qp = proxsuite.proxqp.dense.QP(n, 0, 0, True)  # box constraints only
        self.qp.settings.eps_abs = 1e-9
        self._lower = np.tile(-self.u_max, self.N)
        self._upper = np.tile(self.u_max, self.N)
        self._initialised = False
        self.plan = np.zeros((self.N, 3))
        # du = D U - d0: differences of consecutive inputs
        D = np.eye(n)
        D[3:, :-3] -= np.eye(n - 3)
        self._D = D
        self._Wu = np.diag(np.tile(self.w_u, self.N))

    # ------------------------------------------------------------------ model
    def _linearise(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Discrete ``x+ = A x + B u + c`` about ``(x, u)`` (second-order in ``dt``)."""
        f = self.model.derivative
        f0 = f(x, u)
        eps = 1e-6
        A = np.column_stack([(f(x + eps * e, u) - f0) / eps for e in np.eye(8)])
        B = np.column_stack([(f(x, u + eps * e) - f0) / eps for e in np.eye(3)])
        dt = self.dt
        Ad = np.eye(8) + dt * A + 0.5 * dt * dt * A @ A
        Bd = dt * B + 0.5 * dt * dt * A @ B
        cd = dt * f0 + 0.5 * dt * dt * A @ f0 - Ad @ x - Bd @ u + x
        return Ad, Bd, cd

    def error_map(self) -> tuple[np.ndarray, np.ndarray]:
        """``e = E x - e_ref``: rows for p_Bx, p_Bz and q - q_ref (q_ref from theta)."""
        E = np.zeros((3, 8))
        E[0, 0] = E[1, 1] = 1.0
        E[2, 2] = 1.0  # q
        E[2, 3] = 1.0  # + theta  (q - q_ref = q + theta + psi0 + q_c)
        offset = np.array([0.0, 0.0, self.psi0 + self.q_c])
        return E, offset

    # ------------------------------------------------------------------ tick
    def step(
        self,
        x: np.ndarray,
        u_prev: np.ndarray,
        reference: Callable[[int], np.ndarray],
    ) -> MPCResult:
        """Plan from state ``x = [q_dp, q_dp']`` with the last applied input ``u_prev``.

        Args:
            reference: ``k -> p_B,ref`` (x, z) at step ``k = 1..N`` of the horizon [m].
        """
        start = time.perf_counter()
        N = self.N
        Ad, Bd, cd = self._linearise(x, u_prev)
        E, e_off = self.error_map()
        # condensed prediction: x_k = Phi_k x + sum_j Gam_kj u_j + lam_k
        Gam = np.zeros((3 * N, 3 * N))
        rhs = np.zeros(3 * N)  # e_k with U = 0
        xk = x.copy()
        powers = [np.eye(8)]
        for _ in range(N):
            powers.append(Ad @ powers[-1])
        EB = [E @ powers[i] @ Bd for i in range(N)]
        for k in range(1, N + 1):
            xk = Ad @ xk + cd
            ref = reference(k)
            rhs[3 * (k - 1) : 3 * k] = E @ xk + e_off - np.array([ref[0], ref[1], 0.0])
            for j in range(k):
                Gam[3 * (k - 1) : 3 * k, 3 * j : 3 * j + 3] = EB[k - 1 - j]
        We = np.diag(np.tile(self.w_e, N))
        d0 = np.zeros(3 * N)
        d0[:3] = u_prev
        H = Gam.T @ We @ Gam + self._D.T @ self._Wu @ self._D
        g = Gam.T @ We @ rhs - self._D.T @ self._Wu @ d0
        H = 0.5 * (H + H.T)
        guess = np.vstack((self.plan[1:], self.plan[-1:])).ravel()  # shifted previous plan
        t_solve = time.perf_counter()
        if not self._initialised:
            self._H, self._g = H, g  # ProxQP may keep views: keep the arrays alive
            self.qp.init(H, g, None, None, None, None, None, self._lower, self._upper)
            self._initialised = True
        else:
            self._H, self._g = H, g
            self.qp.update(H=H, g=g)
        self.qp.solve(guess, None, None)
        solve_us = (time.perf_counter() - t_solve) * 1e6
        status = str(self.qp.results.info.status)
        ok = status.endswith("PROXQP_SOLVED") and np.all(np.isfinite(self.qp.results.x))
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
