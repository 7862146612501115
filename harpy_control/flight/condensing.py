"""Condensing an MPC's horizon into one dense QP in the stacked inputs.

The model of one tick is affine and held over the horizon: on ``z = [x; 1]``

    z_{k+1} = F z_k + [B; 0] u_k,        F = [[A, c], [0, 1]],

the cost is a sum of squares of weighted errors, ``|Ew_k [E | e0] z_k - r_k|^2`` for
``k = 1..N`` (one weighting ``W^1/2`` along the horizon, another at its end, e.g. ``L^T`` with
``L L^T = W + P_e``), and of weighted input changes ``|W_u^1/2 (u_k - u_{k-1})|^2`` with
``u_{-1}`` the input applied last. With ``U = [u_0, ..., u_{N-1}]`` the weighted errors are
``Gam U + rhs``, ``Gam`` lower block-Toeplitz in ``Ew E A^i B``, and the QP is

    min 1/2 U^T H U + g^T U,   H = 2 (Gam^T Gam + D^T W_u D),   g = 2 (Gam^T rhs - W_u u_{-1}),

scaled to unit size (its largest diagonal entry 1). :class:`Condensing` builds it with few
array operations (each costs more than its arithmetic at these sizes) into arrays allocated
once: the responses ``S_i = F^i [[B, x], [0, 1]]`` by doubling, their projection on both
weightings in one product, one gather into ``[Gam | rhs]``, and one product for ``H`` and
``g``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Condensing"]


def _toeplitz_gather(N: int, m: int) -> np.ndarray:
    """Indices of the weighted ``[Gam | rhs]`` (m N, 3 N + 1), for ``m`` error rows and 3
    inputs, in the projections of ``S_i^T = [A^i B | z_i]^T`` on both error weightings side by
    side, ((N + 1) 4, 2 m), flattened with one zero appended for the blocks above the
    diagonal: block ``(k, j)`` of ``Gam`` is ``Ew E A^(k-j) B`` and ``rhs_k`` is ``Ew e(z_k+1)``,
    in the terminal weighting (columns m:2m) in the last block row. One gather builds the whole
    lower block-Toeplitz matrix."""
    nu = 3
    n = nu * N
    w = 2 * m  # both weightings' rows in one projection row
    per = nu + 1  # rows of S_i^T: the inputs' responses, then z_i
    k, e, j, i = np.meshgrid(np.arange(N), np.arange(m), np.arange(N), np.arange(nu),
                             indexing="ij")  # fmt: skip
    rows = e + m * (k == N - 1)
    gather = np.empty((N, m, n + 1), dtype=np.intp)
    blocks = np.where(k >= j, (per * (k - j) + i) * w + rows, per * (N + 1) * w)
    gather[:, :, :n] = blocks.reshape(N, m, n)
    gather[:, :, n] = (per * (k[..., 0, 0] + 1) + nu) * w + rows[..., 0, 0]
    return gather.reshape(m * N, n + 1)


def _doubling(stack: np.ndarray, N: int, per: int) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """The products that fill ``S_1 .. S_N`` (``S_i = F^i S_0``, transposed in rows ``per i
    .. per (i + 1) - 1`` of ``stack``) from ``S_0`` by doubling, as ``(source, destination,
    square)`` views: with ``P = F^p``, ``S_f .. S_f+t-1 = P (S_f-p .. S_f-p+t-1)`` for up to
    ``p`` blocks in one product, and ``P`` squared once ``f = 2p`` blocks are filled and more
    than ``p`` remain. For N = 10: 4 products and 2 squarings where one product a block takes
    10, each costing more in call overhead than in arithmetic."""
    steps = []
    filled, p = 1, 1
    while filled <= N:
        take = min(p, N + 1 - filled)
        source = stack[per * (filled - p) : per * (filled - p + take)]
        destination = stack[per * filled : per * (filled + take)]
        filled += take
        square = filled == 2 * p and N + 1 - filled > p
        steps.append((source, destination, square))
        p *= 2 if square else 1
    return steps


class Condensing:
    """The dense QP of an ``N``-step horizon of 8 states, 3 inputs and 8 error rows.

    Args:
        N: Horizon.
        w_u: Weights of the input changes, (3,).

    The arrays it returns are its own, overwritten at the next call (copy to keep them).
    """

    NX, NU, NE = 8, 3, 8

    def __init__(self, N: int, w_u: np.ndarray) -> None:
        nx, nu, ne = self.NX, self.NU, self.NE
        self.N = N
        n = nu * N
        per = nu + 1
        # du = D U - d0: differences of consecutive inputs
        D = np.eye(n)
        D[nu:, :-nu] -= np.eye(n - nu)
        Wu = np.diag(np.tile(np.asarray(w_u, dtype=float), N))
        self._DWD2 = 2.0 * (D.T @ Wu @ D)  # H is summed twice
        self._DW0 = (D.T @ Wu)[:, :nu]
        self._gather = _toeplitz_gather(N, ne)
        self._stack = np.zeros((per * (N + 1), nx + 1))  # S_i^T in rows per i .. per i + 3
        self._stack[nu, nx] = 1.0
        self._doubling = _doubling(self._stack, N, per)
        self._squares = [np.empty((nx + 1, nx + 1)) for _ in self._doubling]
        self._projected = np.zeros(per * (N + 1) * 2 * ne + 1)  # the last entry stays zero
        self._projected_rows = self._projected[:-1].reshape(per * (N + 1), 2 * ne)
        self._G = np.empty((ne * N, n + 1))
        self._Hg = np.empty((n, n + 1))
        self._H = np.empty((n, n))
        self._g = np.empty(n)

    @property
    def input_change_cost(self) -> tuple[np.ndarray, np.ndarray]:
        """The input changes' part of the QP before the unit scale, read-only: ``2 D^T W_u D``
        (3N, 3N), added to ``H``, and the first three columns of ``D^T W_u`` (3N, 3), whose
        product with the last input is taken from ``g``."""
        hessian, gradient = self._DWD2.view(), self._DW0.view()
        hessian.setflags(write=False)
        gradient.setflags(write=False)
        return hessian, gradient

    def weighted_rows(
        self,
        F: np.ndarray,
        B: np.ndarray,
        x: np.ndarray,
        weighted_error_map: np.ndarray,
        weighted_targets: np.ndarray,
    ) -> np.ndarray:
        """``[Gam | rhs]`` (8N, 3N + 1): the weighted errors ``Gam U + rhs`` along the horizon.

        Args:
            F: The augmented model (9, 9); B: its input matrix (8, 3); x: the state now (8,).
            weighted_error_map: ``(Ew [E | e0])^T`` (9, 16), both weightings side by side.
            weighted_targets: ``Ew_k r_k`` per step, (N, 8) (the last in the terminal one).
        """
        nx, nu = self.NX, self.NU
        stack = self._stack
        stack[:nu, :nx] = B.T
        stack[nu, :nx] = x
        power = F.T
        for (src, dst, square), buffer in zip(self._doubling, self._squares, strict=True):
            np.dot(src, power, out=dst)  # (np.dot: less overhead than matmul)
            if square:
                power = np.dot(power, power, out=buffer)
        np.dot(stack, weighted_error_map, out=self._projected_rows)
        G = self._projected.take(self._gather, out=self._G)
        G[:, -1] -= weighted_targets.ravel()
        return G

    def qp(self, G: np.ndarray, u_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``H`` and ``g`` of the weighted rows ``G`` and the last input, unit-scaled."""
        n = self.NU * self.N
        Hg = np.matmul(G[:, :n].T, G, out=self._Hg)  # [Gam^T Gam | Gam^T rhs]
        H = np.add(Hg[:, :n], Hg[:, :n].T, out=self._H)  # twice, exactly symmetric
        H += self._DWD2
        # unit scale: H is positive semi-definite, so its largest entry is on its diagonal
        norm = 1.0 / max(1.0, 0.5 * H.diagonal().max())
        H *= 0.5 * norm
        g = np.subtract(Hg[:, n], np.dot(self._DW0, u_prev), out=self._g)
        g *= norm
        return H, g
