"""The GRF constraints in 3-D against the rows written out here: each foot's friction
pyramid ``|f_x|, |f_y| <= mu f_z`` and load ``f_z >= u_z,min`` on models with sideways (y)
forces and references, the total force's model, the finite-difference linearisation of a
curved model about its point, the anchored split, and the double-support split's statics
with the feet above the ground."""

from __future__ import annotations

import numpy as np
import pytest

from harpy_control.erg.grf_constraints import (
    GRFConstraints,
    double_support_split,
    double_support_split_matrix,
)

RNG = np.random.default_rng(31)
MU, FMIN = 0.6, 5.0


def rows_on(f: np.ndarray, load: bool = True) -> list[float]:
    """mu f_z -+ f_x, mu f_z -+ f_y, then f_z - u_z,min."""
    out = [MU * f[2] - f[0], MU * f[2] + f[0], MU * f[2] - f[1], MU * f[2] + f[1]]
    return out + ([f[2] - FMIN] if load else [])


def test_per_foot_rows_with_sideways_forces_and_references() -> None:
    F = np.array([[3.0, -2.0, 30.0], [-1.5, 2.5, 20.0], [0.5, 0.5, 10.0]])
    G = RNG.normal(scale=50.0, size=(3, 3, 3))
    x0 = np.array([0.02, -0.03, 0.7])
    support = np.array([True, False, True])
    loads = np.array([True, False, False])
    cons = GRFConstraints.from_affine_feet(F, G, x0, MU, FMIN, support, normal_rows=loads)
    assert cons.J.shape == (9, 3)
    for x in (x0, x0 + np.array([0.01, 0.02, -0.01]), np.zeros(3)):
        f = [F[k] + G[k] @ (x - x0) for k in range(3)]
        expected = rows_on(f[0]) + rows_on(f[2], load=False)
        np.testing.assert_allclose(cons.values(x), expected, rtol=0.0, atol=1e-10)
        np.testing.assert_allclose(cons.f0 + cons.G @ x, sum(f), rtol=0.0, atol=1e-10)


def test_from_feet_linearises_a_curved_model_about_its_point() -> None:
    """f_k(x) = F_k + G_k x + q_k |x|^2: the rows about `around` are those of its tangent
    model there, f_k(x1) + (G_k + 2 q_k x1^T)(x - x1), to the forward difference's
    O(delta) = 1e-4 error."""
    F = np.array([[1.0, -0.5, 30.0], [-1.0, 0.5, 25.0]])
    G = RNG.normal(scale=20.0, size=(2, 3, 3))
    q = np.array([[2.0, -3.0, 4.0], [-1.0, 2.0, 3.0]])

    def model(x):
        return F + G @ x + q * float(x @ x)

    x1 = np.array([0.3, -0.4, 0.5])
    cons = GRFConstraints.from_feet(model, MU, FMIN, np.array([True, True]), around=x1)
    for x in (x1, x1 + np.array([0.01, 0.02, 0.01])):
        f = [model(x1)[k] + (G[k] + 2.0 * np.outer(q[k], x1)) @ (x - x1) for k in range(2)]
        np.testing.assert_allclose(cons.values(x), rows_on(f[0]) + rows_on(f[1]), atol=2e-3)


def test_from_model_load_rows_ignore_the_sideways_force() -> None:
    """Without a split a supporting foot's load row is share * f_z - u_z,min, whatever f_y."""
    Gm = np.array([[300.0, 20.0, 10.0], [40.0, 80.0, -30.0], [20.0, 15.0, 500.0]])
    f_at_zero = np.array([1.0, -6.0, 40.0])
    shares = np.array([0.7, 0.3])
    cons = GRFConstraints.from_model(lambda x: f_at_zero + Gm @ x, MU, FMIN, shares)
    for x in (np.zeros(3), np.array([0.01, 0.03, -0.02])):
        f = f_at_zero + Gm @ x
        expected = rows_on(f)[:4] + [0.7 * f[2] - FMIN, 0.3 * f[2] - FMIN]
        np.testing.assert_allclose(cons.values(x), expected, rtol=0.0, atol=1e-7)


def test_from_model_with_an_anchored_split() -> None:
    """The split anchored to measured forces: each load row is n_meas_k + S_k (f - f_meas)
    - u_z,min, with S by statics (hand-computed: body 0.7 above the feet, feet at +0.15 and
    -0.15 from the body, S_front = (-0.7, 0, 0.15) / 0.3)."""
    body = np.array([0.0, 0.0, 0.7])
    feet = np.array([[0.15, 0.04, 0.0], [-0.15, -0.04, 0.0]])
    f_meas, n_meas = np.array([2.0, 0.0, 38.0]), np.array([22.0, 17.0])
    split = double_support_split(body, feet, (f_meas, n_meas))
    front = np.array([-0.7, 0.0, 0.15]) / 0.3
    S = np.array([front, np.array([0.0, 0.0, 1.0]) - front])
    Gm = np.array([[300.0, 0.0, 10.0], [0.0, 80.0, 0.0], [20.0, 0.0, 500.0]])
    f_at_zero = np.array([1.0, -0.5, 40.0])
    cons = GRFConstraints.from_model(
        lambda x: f_at_zero + Gm @ x, MU, FMIN, np.array([0.5, 0.5]), normal_split=split
    )
    for x in (np.zeros(3), np.array([0.01, -0.01, 0.004])):
        f = f_at_zero + Gm @ x
        normal = n_meas + S @ (f - f_meas)
        np.testing.assert_allclose(cons.values(x), rows_on(f)[:4] + list(normal - FMIN), atol=1e-7)


@pytest.mark.parametrize("apart", [0.001, 0.3])
def test_the_split_statics_with_raised_feet(apart: float) -> None:
    """Feet 0.05 above the ground, the body 0.7: h = 0.65. For any total force the normal
    forces sum to f_z and their moment about the body is -h f_x; feet 1 mm apart are apart."""
    body = np.array([0.0, 0.0, 0.7])
    feet = np.array([[apart, 0.0, 0.05], [0.0, 0.0, 0.05]])
    S = double_support_split_matrix(body, feet)
    assert S is not None
    for f in (np.array([5.0, 0.0, 40.0]), np.array([-3.0, 1.0, 20.0])):
        n = S @ f
        assert n.sum() == pytest.approx(f[2], rel=1e-12)
        moment = (feet[0, 0] - body[0]) * n[0] + (feet[1, 0] - body[0]) * n[1]
        assert moment == pytest.approx(-0.65 * f[0], rel=1e-9)
