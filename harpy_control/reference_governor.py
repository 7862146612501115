"""Explicit Reference Governor for affine constraints (section III-B).

The ERG filters a desired reference ``x_r`` into an applied reference ``x_w`` that keeps the
constraints ``h(x_w) = J x_w + d >= 0`` while staying as close to ``x_r`` as it can, in the
metric of the Lyapunov function ``V = (x_r - x_w)^T P (x_r - x_w)``. The update law
(eq:erg_update, eq:erg_update_v)::

    x_w' = v_r + v_t + v_n
    v_r  = a_r (x_r - x_w)                       straight to the target
    v_t  = a_t Pi_N (x_r - x_w)                  along the boundary: Pi_N projects on the
                                                 null space N of the rows x_r violates
                                                 (and, from a feasible x_w, that are
                                                 active at x_w: see _blocking)
    v_n  = a_n r_k r_k^T (x_r - x_w)             across the boundary, row k = argmin h_w

with the switching gains of eq:erg_update_alpha. ``Pi_N`` is the P-orthogonal projector on
``N`` (``N N^T`` for ``P = I``, as in the paper), so that ``V`` never increases under
``v_r + v_t``. The law is integrated at the controller's rate by explicit Euler, and a step
that starts feasible is shortened, if needed, to end on the boundary (exact for affine
constraints): a discrete ERG that never overshoots into ``h < 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ERGBranch", "ERGStep", "ExplicitReferenceGovernor"]


@dataclass(frozen=True)
class ERGBranch:
    """Which gains of eq:erg_update_alpha were active.

    Attributes:
        alpha_r: ``alpha_hat_r != 0``.
        alpha_t: ``alpha_hat_t != 0``.
        alpha_n: Sign of ``alpha_hat_n``: +1, -1 or 0.
    """

    alpha_r: bool
    alpha_t: bool
    alpha_n: int

    @property
    def code(self) -> int:
        """A small integer for the record, ``6 r + 3 t + (n + 1)`` in 0..8."""
        return 6 * int(self.alpha_r) + 3 * int(self.alpha_t) + (self.alpha_n + 1)


@dataclass(frozen=True)
class ERGStep:
    """One ERG update.

    Attributes:
        x_w: The applied reference after the step.
        h_r: Constraint values at the desired reference.
        h_w: Constraint values at the applied reference after the step.
        V: Lyapunov function after the step.
        branch: The active switching branch.
        clipped: Whether the step was shortened to stop on the boundary.
    """

    x_w: np.ndarray
    h_r: np.ndarray
    h_w: np.ndarray
    V: float
    branch: ERGBranch
    clipped: bool


class ExplicitReferenceGovernor:
    """ERG for ``J x + d >= 0``.

    Args:
        dim: Dimension of the reference.
        alpha: Default rate for ``alpha_r``, ``alpha_t`` and ``alpha_n`` [1/s] (paper: 5).
        dt: Integration step, the controller's period [s].
        P: Metric of ``V`` (positive definite), identity by default.
        alpha_r, alpha_t, alpha_n: Individual rates, ``alpha`` when ``None``.
        tol: Constraint values above ``-tol`` count as satisfied (round-off).
    """

    def __init__(
        self,
        dim: int,
        alpha: float = 5.0,
        dt: float = 0.01,
        P: np.ndarray | None = None,
        alpha_r: float | None = None,
        alpha_t: float | None = None,
        alpha_n: float | None = None,
        tol: float = 1e-9,
    ) -> None:
        self.dim = dim
        self.dt = float(dt)
        self.alpha_r = float(alpha if alpha_r is None else alpha_r)
        self.alpha_t = float(alpha if alpha_t is None else alpha_t)
        self.alpha_n = float(alpha if alpha_n is None else alpha_n)
        self.tol = float(tol)
        self.P = np.eye(dim) if P is None else np.asarray(P, dtype=float)
        if self.P.shape != (dim, dim) or np.linalg.eigvalsh(self.P).min() <= 0.0:
            raise ValueError("P must be a symmetric positive-definite matrix of the reference size")
        self._P_inv = np.linalg.inv(self.P)
        self._eye = np.eye(dim)
        self._eye.setflags(write=False)

    def lyapunov(self, x_r: np.ndarray, x_w: np.ndarray) -> float:
        e = x_r - x_w
        return float(e @ self.P @ e)

    def branch(self, h_r: np.ndarray, h_w: np.ndarray) -> ERGBranch:
        """The switching gains of eq:erg_update_alpha for these constraint values.

        Values within ``tol`` of zero count as on the boundary (feasible): a reference
        left on the boundary by a clipped step is not kicked by its round-off.
        """
        min_r = min(h_r.tolist(), default=math.inf)
        min_w = min(h_w.tolist(), default=math.inf)
        if min_w > -self.tol:
            min_w = max(min_w, 0.0)
        a_r = min_w >= 0.0 or min_r >= 0.0
        a_t = min_w >= 0.0 or min_r < 0.0
        if min_w <= min_r < 0.0:
            a_n = 1
        elif min_r < min_w < 0.0:
            a_n = -1
        else:
            a_n = 0
        return ERGBranch(a_r, a_t, a_n)

    def _blocking(
        self, J: np.ndarray, h_r: np.ndarray, h_w: np.ndarray, w_feasible: bool | None = None
    ) -> np.ndarray:
        """Rows of ``C_r``: violated by ``x_r`` and (when ``x_w`` is feasible) active at
        ``x_w``. The paper takes every row ``x_r`` violates; on a polyhedron where ``x_w``
        has reached only some of them, that null space stalls it off the minimiser."""
        violated = h_r < 0.0
        if w_feasible is None:
            w_feasible = bool(h_w.size) and float(h_w.min()) > -self.tol
        if w_feasible:
            violated &= h_w <= self.tol * 10.0
        return J[violated]

    def _tangent_projector(self, rows: np.ndarray) -> np.ndarray:
        """P-orthogonal projector on the null space of ``rows``:
        ``I - P^-1 A^T (A P^-1 A^T)^+ A`` (one row: a rank-one update; rank-deficient sets
        through the pseudo-inverse)."""
        k = rows.shape[0]
        if k == 0:
            return self._eye
        pa = self._P_inv @ rows.T  # (dim, k)
        gram = rows @ pa
        if k == 1:
            g = float(gram[0, 0])
            if g <= 1e-24:
                return self._eye
            return self._eye - np.outer(pa[:, 0], rows[0]) / g
        return self._eye - pa @ np.linalg.pinv(gram, rcond=1e-12, hermitian=True) @ rows

    def velocity(
        self, x_w: np.ndarray, x_r: np.ndarray, J: np.ndarray, d: np.ndarray
    ) -> tuple[np.ndarray, ERGBranch, np.ndarray, np.ndarray]:
        """``x_w'`` (eq:erg_update) and the branch, ``h_r`` and ``h_w`` it was taken from."""
        h_r = J @ x_r + d
        h_w = J @ x_w + d
        br = self.branch(h_r, h_w)
        e = x_r - x_w
        v = np.zeros(self.dim)
        if br.alpha_r:
            v += self.alpha_r * e
        if br.alpha_t:
            v += self.alpha_t * (self._tangent_projector(self._blocking(J, h_r, h_w)) @ e)
        if br.alpha_n:
            k = int(np.argmin(h_w))
            row = J[k] / max(float(np.linalg.norm(J[k])), 1e-300)
            v += br.alpha_n * self.alpha_n * row * float(row @ e)
        return v, br, h_r, h_w

    def _feasible_fraction(self, h: np.ndarray, J: np.ndarray, step: np.ndarray) -> float:
        """Largest ``tau`` in [0, 1] with ``h + tau J step >= 0`` (for ``h >= 0``); a row
        already on its boundary that the step only grazes (round-off) does not block."""
        return self._fraction(h, J @ step, step)

    def _fraction(self, h: np.ndarray, rate_arr: np.ndarray, step: np.ndarray) -> float:
        """:meth:`_feasible_fraction` with the step's rate ``J step`` given."""
        rate = rate_arr.tolist()
        limit = -self.tol * math.sqrt(float(step @ step))
        tau = 1.0
        for h_k, r_k in zip(h.tolist(), rate, strict=True):
            if r_k < limit:
                tau = min(tau, -h_k / r_k)
        return max(0.0, tau)

    def update(
        self,
        x_w: np.ndarray,
        x_r: np.ndarray,
        J: np.ndarray,
        d: np.ndarray,
        x_r_rate: np.ndarray | None = None,
    ) -> ERGStep:
        """One step of the ERG at the controller's rate.

        From a feasible ``x_w``, a step that would cross the boundary stops on it, and the
        rest of the period follows the branch that the continuous law switches to there
        (``alpha_r`` off: it slides along the boundary with ``v_t``).

        Args:
            x_w: Applied reference now.
            x_r: Desired reference.
            J: Constraint rows (m, dim) at the current state.
            d: Constraint offsets (m,).
            x_r_rate: Rate of the desired reference, if it moves [1/s]: ``x_w`` first moves
                with it as far as the constraints allow (the law of eq:erg_update is derived
                for a constant ``x_r``; without this a moving reference is tracked with a lag
                of about ``x_r' / alpha``).
        """
        x_w = np.asarray(x_w, dtype=float)
        x_r = np.asarray(x_r, dtype=float)
        if x_r_rate is not None and np.any(x_r_rate):
            carry = self.dt * np.asarray(x_r_rate, dtype=float)
            h_now = J @ x_w + d
            if h_now.size and h_now.min() > -self.tol:
                carry = self._feasible_fraction(np.maximum(h_now, 0.0), J, carry) * carry
            x_w = x_w + carry
        v, br, h_r, h_w = self.velocity(x_w, x_r, J, d)
        step = self.dt * v
        clipped = False
        new = x_w + step
        rate = J @ step
        if h_w.size and min(h_w.tolist()) > -self.tol:
            h_w = np.maximum(h_w, 0.0)
            tau = self._fraction(h_w, rate, step)
            if tau < 1.0:
                clipped = True
                boundary = x_w + tau * step
                h_b = np.maximum(h_w + tau * rate, 0.0)  # h is affine: h(x_w + s) = h + J s
                blocking = self._blocking(J, h_r, h_b, w_feasible=True)
                slide = self.alpha_t * (self._tangent_projector(blocking) @ (x_r - boundary))
                rest = (1.0 - tau) * self.dt * slide
                rate_rest = J @ rest
                new = boundary + self._fraction(h_b, rate_rest, rest) * rest
        h_new = J @ new + d  # the applied reference's own constraint values
        return ERGStep(new, h_r, h_new, self.lyapunov(x_r, new), br, clipped)
