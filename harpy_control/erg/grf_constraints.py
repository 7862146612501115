"""Harpy's ground-force constraints as affine functions of the applied reference.

eq:erg_constraints on the ground force the tracking law demands from the support feet
(the VLIP's prediction, :meth:`VLIP.command`), per loaded foot ``k`` with load share
``s_k`` of the total ``f(x_w)``::

    mu f_z - f_x >= 0,  mu f_z + f_x >= 0,  mu f_z - f_y >= 0,  mu f_z + f_y >= 0
    s_k f_z - u_z,min >= 0

The friction rows are the same for every foot sharing the force in proportion. At a given
state the prediction is affine in the applied reference ``x_w``, ``f = f_0 + G x_w``, so the
constraints are ``h = J x_w + d`` with ``J = A G`` and ``d = A f_0 - b``; ``G`` and ``f_0``
are given in closed form (:meth:`GRFConstraints.from_affine_feet`, the walking controller's
way) or read off the model itself by finite differences around the current applied
reference (exact for an affine model; the local slope when a binding thrust budget curves
it).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "GRFConstraints",
    "double_support_split",
    "double_support_split_matrix",
    "friction_pyramid_rows",
]


def friction_pyramid_rows(mu: float) -> np.ndarray:
    """Rows ``A`` with ``A f >= 0`` for the friction pyramid ``|f_x|, |f_y| <= mu f_z``."""
    return np.array([[-1.0, 0.0, mu], [1.0, 0.0, mu], [0.0, -1.0, mu], [0.0, 1.0, mu]], dtype=float)


def double_support_split_matrix(body: np.ndarray, feet: np.ndarray) -> np.ndarray | None:
    """The linear map ``S`` (2, 3) from a total ground force ``f`` to each foot's normal
    force, by statics in the sagittal plane: the feet's forces (sharing one tangential ratio)
    have no moment about the body, ``sum_k (x_k - x_B) f_kz = -h f_x`` with
    ``sum_k f_kz = f_z`` (``h`` the body's height above the feet). A fore-aft push unloads
    the rear foot: the map predicts tipping. ``None`` when the feet are not apart fore-aft
    (the split is then undetermined)."""
    dx = feet[:, 0] - body[0]
    h = float(body[2] - feet[:, 2].mean())
    if len(feet) != 2 or abs(dx[0] - dx[1]) < 1e-3:
        return None
    front = np.array([-h, 0.0, -dx[1]]) / (dx[0] - dx[1])
    return np.array([front, np.array([0.0, 0.0, 1.0]) - front])


def double_support_split(
    body: np.ndarray,
    feet: np.ndarray,
    measured: tuple[np.ndarray, np.ndarray] | None = None,
) -> Callable[[np.ndarray], np.ndarray] | None:
    """Each foot's normal force for a total ground force ``f``: the map of
    :func:`double_support_split_matrix` as a function, anchored, when ``measured`` gives
    the measured total force and normal forces, to them (the split of the change from the
    measured total added to the measured normal forces). ``None`` when the feet are not
    apart fore-aft."""
    S = double_support_split_matrix(body, feet)
    if S is None:
        return None
    if measured is None:
        return S.dot  # f -> S f
    f_meas, n_meas = (np.asarray(a, dtype=float) for a in measured)

    def anchored(f: np.ndarray) -> np.ndarray:
        return n_meas + S @ (f - f_meas)

    return anchored


def _linearise(
    model: Callable[[np.ndarray], np.ndarray], around: np.ndarray | None, delta: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x0, model(x0), d model / d x)`` by forward differences; the derivative's last
    axis is the reference's."""
    x0 = np.zeros(3) if around is None else np.asarray(around, dtype=float)
    value = np.asarray(model(x0), dtype=float)
    columns = [(np.asarray(model(x0 + delta * e), dtype=float) - value) / delta for e in np.eye(3)]
    return x0, value, np.stack(columns, axis=-1)


@dataclass(frozen=True)
class GRFConstraints:
    """``h(x_w) = J x_w + d >= 0`` at one state.

    Attributes:
        J: Constraint rows (4 + n_loaded, 3).
        d: Offsets.
        f0: Predicted ground force at ``x_w = 0`` [N].
        G: Its sensitivity to ``x_w`` [N/m].
    """

    J: np.ndarray
    d: np.ndarray
    f0: np.ndarray
    G: np.ndarray

    @classmethod
    def from_model(
        cls,
        ground_force: Callable[[np.ndarray], np.ndarray],
        mu: float,
        min_normal_force: float,
        shares: np.ndarray,
        around: np.ndarray | None = None,
        delta: float = 1e-4,
        normal_split: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> GRFConstraints:
        """Build the constraints from an affine ground-force model ``x_w -> f``.

        Args:
            ground_force: The predicted total ground force for an applied reference [N].
            mu: Friction coefficient the controller assumes.
            min_normal_force: ``u_z,min`` per loaded foot [N].
            shares: Load share of each foot (sum 1); feet with share 0 are not in support.
            around: Applied reference to linearise about (the current one) [m].
            delta: Finite step [m] (exact for affine pieces wider than it).
            normal_split: Affine map from the total force to each foot's normal force
                (e.g. :func:`double_support_split`); ``None``: ``shares * f_z``.
        """
        x0, fx, G = _linearise(ground_force, around, delta)
        f0 = fx - G @ x0
        rows = [friction_pyramid_rows(mu)]
        offsets = [np.zeros(4)]
        if normal_split is not None:
            n0 = np.asarray(normal_split(np.zeros(3)), dtype=float)
            split = np.column_stack([normal_split(e) - n0 for e in np.eye(3)])  # (n_feet, 3)
            for k, s in enumerate(shares):
                if s > 0.0:
                    rows.append(split[k : k + 1])
                    offsets.append(np.array([n0[k] - min_normal_force]))
        else:
            for s in shares:
                if s > 0.0:
                    rows.append(np.array([[0.0, 0.0, float(s)]]))
                    offsets.append(np.array([-min_normal_force]))
        A = np.vstack(rows)
        b = np.concatenate(offsets)
        return cls(J=A @ G, d=A @ f0 + b, f0=f0, G=G)

    @classmethod
    def from_feet(
        cls,
        foot_forces: Callable[[np.ndarray], np.ndarray],
        mu: float,
        min_normal_force: float,
        support: np.ndarray,
        around: np.ndarray | None = None,
        delta: float = 1e-4,
    ) -> GRFConstraints:
        """Per-foot constraints from a model ``x_w -> (n_feet, 3)`` of each foot's force,
        linearised by finite differences around ``around``: :meth:`from_affine_feet`."""
        x0, F, G = _linearise(foot_forces, around, delta)
        return cls.from_affine_feet(F, G, x0, mu, min_normal_force, support)

    @classmethod
    def from_affine_feet(
        cls,
        F: np.ndarray,
        G: np.ndarray,
        x0: np.ndarray,
        mu: float | Sequence[float],
        min_normal_force: float,
        support: np.ndarray,
        normal_rows: np.ndarray | None = None,
    ) -> GRFConstraints:
        """Per-foot constraints from each foot's affine force model
        ``f_k(x_w) = F_k + G_k (x_w - x0)``: for each support foot, its friction pyramid and
        ``f_kz >= u_z,min``.

        Args:
            F: Each foot's force at ``x0`` (n_feet, 3) [N].
            G: Its Jacobian with respect to the applied reference (n_feet, 3 force, 3 ref)
                [N/m].
            x0: The applied reference the model is taken about [m].
            mu: Friction coefficient the controller assumes, one for all feet or one per
                foot (the surface under each).
            min_normal_force: ``u_z,min`` per support foot [N].
            support: Which feet are in support (n_feet,) bool.
            normal_rows: Which support feet get the ``u_z,min`` row (n_feet,) bool; all of
                them when ``None``. A foot that is loaded but about to lift off keeps its
                friction pyramid and has no minimum load.

        Rows come foot by foot: four friction rows, then the load row if the foot has one.
        ``f0`` and ``G`` then hold the total force and its sensitivity.
        """
        # the rows A = [friction_pyramid_rows(mu); e_z] applied to each support foot's
        # model (A G_k and A f_k(0) + b, f_k(0) = F_k - G_k x0), written out on floats:
        # 3x3 blocks, where numpy's per-call cost is most of the work
        x = np.asarray(x0, dtype=float).tolist()
        rows: list[list[float]] = []
        offsets: list[float] = []
        on_feet = np.asarray(support).tolist()
        mus = [float(mu)] * len(on_feet) if np.ndim(mu) == 0 else [float(m) for m in mu]  # type: ignore[arg-type]
        loads = on_feet if normal_rows is None else np.asarray(normal_rows).tolist()
        for k, on in enumerate(on_feet):
            if not on:
                continue
            mu = mus[k]
            g0, g1, g2 = G[k].tolist()
            fk = F[k].tolist()
            f = [
                fk[i] - (gi[0] * x[0] + gi[1] * x[1] + gi[2] * x[2])
                for i, gi in enumerate((g0, g1, g2))
            ]
            m2 = [mu * v for v in g2]
            rows += (
                [m - v for m, v in zip(m2, g0, strict=True)],
                [m + v for m, v in zip(m2, g0, strict=True)],
                [m - v for m, v in zip(m2, g1, strict=True)],
                [m + v for m, v in zip(m2, g1, strict=True)],
            )
            offsets += (
                mu * f[2] - f[0],
                mu * f[2] + f[0],
                mu * f[2] - f[1],
                mu * f[2] + f[1],
            )
            if loads[k]:
                rows.append(g2)
                offsets.append(f[2] - min_normal_force)
        total_g = G.sum(axis=0)
        return cls(
            J=np.array(rows).reshape(-1, 3),
            d=np.array(offsets),
            f0=F.sum(axis=0) - total_g @ x0,
            G=total_g,
        )

    def values(self, x_w: np.ndarray) -> np.ndarray:
        """``h(x_w)``."""
        return self.J @ x_w + self.d
