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
                                                 (the first of rows tied within tol)

with the switching gains of eq:erg_update_alpha. ``Pi_N`` is the P-orthogonal projector on
``N`` (``N N^T`` for ``P = I``, as in the paper), so that ``V`` never increases under
``v_r + v_t``. The law is integrated at the controller's rate by explicit Euler, and a step
that starts feasible is shortened, if needed, to end on the boundary (exact for affine
constraints): a discrete ERG that never overshoots into ``h < 0``.

The problems are tiny (Harpy's: 10 rows on a 3-D reference), so an update's cost is numpy's
per-call overhead: the law's logic runs on Python floats (the constraint values as lists),
the projector is applied to its one vector instead of being formed, and products are
``ndarray.dot`` (the same BLAS call and result as ``@``, at half the dispatch cost).

The update runs compiled where it is built (``kernel/erg/erg_kernel.cpp``: the same law,
branch by branch, held to this module's Python by ``tests/twins/test_erg_kernel.py`` to
rounding) unless ``backend="python"`` (``HARPY_ERG`` sets the default;
:mod:`harpy_control.backend`). The Python is the reference and the fallback.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harpy_control.backend import CompiledTwin

__all__ = ["ERG", "ERG_ENV", "ERGBranch", "ERGStep", "ExplicitReferenceGovernor"]

ERG_ENV = "HARPY_ERG"
"""Environment variable: the default ``backend`` of the update (:mod:`harpy_control.backend`)."""

ERG = CompiledTwin("harpy_control.erg._harpy_erg", ERG_ENV, "compiled ERG update")
"""The update's compiled twin (``kernel/erg/erg_kernel.cpp``)."""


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
        carried: The fraction of the desired reference's motion over the period that the
            applied reference followed (1 without a rate, or where the constraints let it).
    """

    x_w: np.ndarray
    h_r: np.ndarray
    h_w: np.ndarray
    V: float
    branch: ERGBranch
    clipped: bool
    carried: float = 1.0


# every branch, made once (ERGBranch is immutable): the update returns one of them
_BRANCHES = {
    (a_r, a_t, a_n): ERGBranch(a_r, a_t, a_n)
    for a_r in (False, True)
    for a_t in (False, True)
    for a_n in (-1, 0, 1)
}


class ExplicitReferenceGovernor:
    """ERG for ``J x + d >= 0``.

    Args:
        dim: Dimension of the reference.
        alpha: Default rate for ``alpha_r``, ``alpha_t`` and ``alpha_n`` [1/s] (paper: 5).
        dt: Integration step, the controller's period [s].
        P: Metric of ``V`` (positive definite), identity by default.
        alpha_r, alpha_t, alpha_n: Individual rates, ``alpha`` when ``None``.
        tol: Constraint values above ``-tol`` count as satisfied (round-off).
        backend: ``"compiled"``, ``"python"`` or ``"auto"`` (the compiled update where it
            loads); ``None``: ``$HARPY_ERG``, else ``auto``.

    Attributes:
        compiled: Whether :meth:`update` runs compiled.
        law_rate: With a deceleration limit: the speed of the last update's own motion
            (beyond the carry along the desired reference's rate) [1/s].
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
        backend: str | None = None,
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
        # None for the identity (the default, the paper's): products with P and P^-1 are
        # then copies, skipped
        identity = np.array_equal(self.P, np.eye(dim))
        self._P_inv: np.ndarray | None = None if identity else np.linalg.inv(self.P)
        self._law_rate = np.zeros(dim)
        module = ERG.load(backend)
        self._kernel = None
        if module is not None:
            self._kernel = module.Governor(
                dim, self.dt, self.alpha_r, self.alpha_t, self.alpha_n, self.tol,
                np.zeros(0) if identity else np.ascontiguousarray(self.P),
            )  # fmt: skip
        self.compiled = self._kernel is not None

    @property
    def law_rate(self) -> np.ndarray:
        return self._kernel.law_rate() if self._kernel is not None else self._law_rate

    @law_rate.setter
    def law_rate(self, value: np.ndarray) -> None:
        value = np.array(value, dtype=float).reshape(self.dim)
        if self._kernel is not None:
            self._kernel.set_law_rate(value)
        else:
            self._law_rate = value

    def lyapunov(self, x_r: np.ndarray, x_w: np.ndarray) -> float:
        e = x_r - x_w
        return float(e.dot(e)) if self._P_inv is None else float(e.dot(self.P).dot(e))

    def branch(self, h_r: np.ndarray, h_w: np.ndarray) -> ERGBranch:
        """The switching gains of eq:erg_update_alpha for these constraint values.

        Values within ``tol`` of zero count as on the boundary (feasible): a reference
        left on the boundary by a clipped step is not kicked by its round-off.
        """
        inf = math.inf
        return self._branch(min(h_r.tolist(), default=inf), min(h_w.tolist(), default=inf))

    def _branch(self, min_r: float, min_w: float) -> ERGBranch:
        """:meth:`branch` from the smallest constraint values, ``min h_r`` and ``min h_w``."""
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
        return _BRANCHES[a_r, a_t, a_n]

    def _blocking(self, violated: list[int], h_w: list[float]) -> list[int]:
        """Rows of ``C_r`` from a feasible ``x_w``: of the rows ``x_r`` violates, those
        active at ``x_w``. The paper takes every row ``x_r`` violates; on a polyhedron where
        ``x_w`` has reached only some of them, that null space stalls it off the minimiser."""
        active = self.tol * 10.0
        return [k for k in violated if h_w[k] <= active]

    def _tangent(self, J: np.ndarray, blocking: list[int], e: np.ndarray) -> np.ndarray:
        """``Pi_N e``: the P-orthogonal projection of ``e`` on the null space of the rows
        ``A = J[blocking]``, ``e - P^-1 A^T (A P^-1 A^T)^+ A e``. Applied to ``e`` rather than
        formed as a matrix (it is used once); no rows: ``e`` itself (``Pi_N = I``); one row:
        a rank-one update; rank-deficient sets through the pseudo-inverse."""
        if not blocking:
            return e
        if len(blocking) == 1:
            row = J[blocking[0]]
            pa = row if self._P_inv is None else self._P_inv.dot(row)
            g = float(row.dot(pa))
            if g <= 1e-24:
                return e
            return e - pa * (float(row.dot(e)) / g)
        rows = J[blocking]
        pa = rows.T if self._P_inv is None else self._P_inv.dot(rows.T)  # (dim, k)
        gram = rows.dot(pa)
        return e - pa.dot(np.linalg.pinv(gram, rcond=1e-12, hermitian=True).dot(rows.dot(e)))

    def velocity(
        self, x_w: np.ndarray, x_r: np.ndarray, J: np.ndarray, d: np.ndarray
    ) -> tuple[np.ndarray, ERGBranch, np.ndarray, np.ndarray]:
        """``x_w'`` (eq:erg_update) and the branch, ``h_r`` and ``h_w`` it was taken from."""
        h_r = J.dot(x_r) + d
        h_w = J.dot(x_w) + d
        h_r_list = h_r.tolist()
        v, br = self._velocity(x_r - x_w, J, h_r_list, h_w.tolist(), _violated(h_r_list))
        return v, br, h_r, h_w

    def _velocity(
        self,
        e: np.ndarray,
        J: np.ndarray,
        h_r: list[float],
        h_w: list[float],
        violated: list[int],
    ) -> tuple[np.ndarray, ERGBranch]:
        """:meth:`velocity` for ``e = x_r - x_w``, from the constraint values as lists (the
        law's logic runs on a few floats, where numpy's per-call cost would dominate) and
        the rows ``x_r`` violates."""
        min_w = min(h_w, default=math.inf)
        br = self._branch(min(h_r, default=math.inf), min_w)
        v = self.alpha_r * e if br.alpha_r else np.zeros(self.dim)
        if br.alpha_t:
            # C_r: from a feasible x_w the violated rows active at x_w, else all violated
            w_feasible = bool(h_w) and min_w > -self.tol
            blocking = self._blocking(violated, h_w) if w_feasible else violated
            v += self.alpha_t * self._tangent(J, blocking, e)
        if br.alpha_n:
            # argmin h_w; of rows tied with the least to within tol, the first (a tie by
            # round-off, as a foot's friction rows mu f_z -+ f_x at f_x = 0, does not
            # turn on the last bit)
            k = next((j for j, h in enumerate(h_w) if h <= min_w + self.tol), 0)
            row = J[k] / max(math.sqrt(float(J[k].dot(J[k]))), 1e-300)
            v += br.alpha_n * self.alpha_n * row * float(row.dot(e))
        return v, br

    def _fraction(self, h: list[float], rate: list[float], step: np.ndarray) -> float:
        """Largest ``tau`` in [0, 1] with ``h + tau rate >= 0`` (for ``h >= 0``) where
        ``rate = J step``; a row already on its boundary that the step only grazes
        (round-off) does not block."""
        limit = -self.tol * math.sqrt(float(step.dot(step)))
        tau = 1.0
        for h_k, r_k in zip(h, rate, strict=True):
            if r_k < limit and -h_k / r_k < tau:
                tau = -h_k / r_k
        return max(0.0, tau)

    def _braked(self, J: np.ndarray, h: list[float], step: np.ndarray, decel: float) -> float:
        """Largest fraction in [0, 1] of ``step`` (made over one period) whose speed toward
        each row's boundary is at most ``sqrt(2 decel dist)``, ``dist = h_k / |J_k|``.

        A row the step nears by less than ``tol`` (``J_k step >= -tol``: a slide along a
        boundary the reference sits on, or a step that is itself round-off) does not brake
        it; and a row within ``tol`` of its boundary counts as on it (``dist = 0``).
        Without both, whether a slide along a boundary moves at all, and the fraction of
        the reference's rate it carries, would turn on the last bits of ``J_k step`` and
        ``h_k`` (the square root's infinite slope at zero; a clipped step ends on the
        boundary by design)."""
        frac = 1.0
        for row, h_k in zip(J, h, strict=True):
            along = float(row.dot(step))
            if along < -self.tol:  # nears the row's boundary
                norm = math.sqrt(float(row.dot(row)))
                toward = -along / (norm * self.dt)
                allowed = math.sqrt(2.0 * decel * (h_k if h_k > self.tol else 0.0) / norm)
                frac = min(frac, allowed / toward)
        return max(0.0, frac)

    def update(
        self,
        x_w: np.ndarray,
        x_r: np.ndarray,
        J: np.ndarray,
        d: np.ndarray,
        x_r_rate: np.ndarray | None = None,
        deceleration: float | None = None,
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
            deceleration: With it [m/s^2], the applied reference moves as a tracker can
                follow: from a feasible ``x_w`` its whole step nears each boundary no
                faster than a stop at this deceleration allows (its speed toward a row at
                most ``sqrt(2 a dist)``, ``dist`` the distance to the row's boundary), so
                it comes to rest on the boundary instead of reaching it at full speed; and
                the law's own motion (beyond the carry along ``x_r_rate``) changes its
                speed by at most ``a dt`` per update, so it catches up with ``x_r``
                gently. ``None``: neither limit (the paper's law).
        """
        if self._kernel is None:
            return self._update_python(x_w, x_r, J, d, x_r_rate, deceleration)
        new, h_r, h_new, V, (a_r, a_t, a_n), clipped, carried = self._kernel.update(
            np.ascontiguousarray(x_w, dtype=float),
            np.ascontiguousarray(x_r, dtype=float),
            np.ascontiguousarray(J, dtype=float),
            np.ascontiguousarray(d, dtype=float),
            _NO_RATE if x_r_rate is None else np.ascontiguousarray(x_r_rate, dtype=float),
            deceleration is not None,
            0.0 if deceleration is None else float(deceleration),
        )
        return ERGStep(new, h_r, h_new, V, _BRANCHES[bool(a_r), bool(a_t), a_n], clipped, carried)

    def _update_python(
        self,
        x_w: np.ndarray,
        x_r: np.ndarray,
        J: np.ndarray,
        d: np.ndarray,
        x_r_rate: np.ndarray | None,
        deceleration: float | None,
    ) -> ERGStep:
        """:meth:`update` in Python: the reference the compiled update is held to."""
        x_w = np.asarray(x_w, dtype=float)
        x_r = np.asarray(x_r, dtype=float)
        x_start = x_w
        carried = 1.0
        if x_r_rate is not None and np.asarray(x_r_rate).any():
            carry = self.dt * np.asarray(x_r_rate, dtype=float)
            h_now = (J.dot(x_w) + d).tolist()
            if h_now and min(h_now) > -self.tol:
                carried = self._fraction(_clamped(h_now), J.dot(carry).tolist(), carry)
                carry = carried * carry
            x_w = x_w + carry
        h_r = J.dot(x_r) + d
        h_w = J.dot(x_w) + d
        h_r_list, h_w_list = h_r.tolist(), h_w.tolist()
        violated = _violated(h_r_list)
        v, br = self._velocity(x_r - x_w, J, h_r_list, h_w_list, violated)
        step = self.dt * v
        clipped = False
        if deceleration is not None:
            # the law's own motion (beyond the carry along x_r's rate) changes its speed
            # by at most a dt per update: x_w catches up with x_r gently
            change = step / self.dt - self._law_rate
            size = math.sqrt(float(change.dot(change)))
            if size > deceleration * self.dt:
                step = self.dt * (self._law_rate + change * (deceleration * self.dt / size))
        new = x_w + step
        if h_w_list and min(h_w_list) > -self.tol:
            h_w_list = _clamped(h_w_list)
            rate = J.dot(step).tolist()
            tau = self._fraction(h_w_list, rate, step)
            if tau < 1.0:
                clipped = True
                boundary = x_w + tau * step
                # h is affine: h(x_w + s) = h + J s
                h_b = _clamped([h + tau * r for h, r in zip(h_w_list, rate, strict=True)])
                tangent = self._tangent(J, self._blocking(violated, h_b), x_r - boundary)
                rest = (1.0 - tau) * self.dt * (self.alpha_t * tangent)
                new = boundary + self._fraction(h_b, J.dot(rest).tolist(), rest) * rest
        if deceleration is not None:
            # the whole motion (carry and law) nears each boundary no faster than a stop
            # at the deceleration allows
            h_start = (J.dot(x_start) + d).tolist()
            frac = 1.0
            if h_start and min(h_start) > -self.tol:
                frac = self._braked(J, _clamped(h_start), new - x_start, deceleration)
            new = x_start + frac * (new - x_start)
            carried *= frac
            self._law_rate = (new - x_start - carried * self.dt * _rate(x_r_rate)) / self.dt
        h_new = J.dot(new) + d  # the applied reference's own constraint values
        return ERGStep(new, h_r, h_new, self.lyapunov(x_r, new), br, clipped, carried)


_NO_RATE = np.zeros(0)


def _rate(x_r_rate: np.ndarray | None) -> np.ndarray | float:
    """The desired reference's rate, 0 without one."""
    return 0.0 if x_r_rate is None else np.asarray(x_r_rate, dtype=float)


def _violated(h: list[float]) -> list[int]:
    """Indices of the rows with ``h < 0``."""
    return [k for k, h_k in enumerate(h) if h_k < 0.0]


def _clamped(h: list[float]) -> list[float]:
    """``max(h, 0)`` per row: a feasible value's round-off below zero counts as zero."""
    return [h_k if h_k > 0.0 else 0.0 for h_k in h]
