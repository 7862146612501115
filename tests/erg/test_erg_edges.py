"""The ERG's edges against hand-computed values: defaults, no constraints, the exact
thresholds (``h = -tol``, a target on its boundary, the active band ``10 tol``), the
deceleration limits (law-rate change and braking before a boundary), the carry's share,
near-parallel blocking rows and input precision. Every expected value is worked out here
from the law as the module's docstrings state it, not taken from the module."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harpy_control.erg.governor import ERGBranch, ExplicitReferenceGovernor

DT, ALPHA = 0.01, 5.0


def test_defaults_are_the_papers_and_each_gain_can_be_set() -> None:
    erg = ExplicitReferenceGovernor(2)
    assert (erg.alpha_r, erg.alpha_t, erg.alpha_n, erg.dt, erg.tol) == (5.0, 5.0, 5.0, 0.01, 1e-9)
    own = ExplicitReferenceGovernor(2, alpha_n=2.5)
    assert (own.alpha_r, own.alpha_t, own.alpha_n) == (5.0, 5.0, 2.5)
    with pytest.raises(ValueError) as err:
        ExplicitReferenceGovernor(2, P=-np.eye(2))
    assert str(err.value) == "P must be a symmetric positive-definite matrix of the reference size"


def test_without_constraints_the_reference_moves_straight() -> None:
    """No rows: every branch gain but the normal one is on, x_w' = (a_r + a_t) e, and with a
    deceleration limit the first step's speed is a dt toward x_r."""
    erg = ExplicitReferenceGovernor(2, alpha=ALPHA, dt=DT)
    J, d = np.zeros((0, 2)), np.zeros(0)
    assert erg.branch(np.zeros(0), np.zeros(0)) == ERGBranch(True, True, 0)
    x_w, x_r = np.array([0.5, -0.25]), np.array([1.5, 0.75])
    v, br, h_r, h_w = erg.velocity(x_w, x_r, J, d)
    np.testing.assert_allclose(v, [10.0, 10.0], rtol=0.0, atol=1e-12)
    assert br == ERGBranch(True, True, 0) and h_r.size == 0 and h_w.size == 0
    res = erg.update(x_w, x_r, J, d)
    np.testing.assert_allclose(res.x_w, [0.6, -0.15], rtol=0.0, atol=1e-12)
    assert res.carried == 1.0 and not res.clipped
    assert res.V == pytest.approx(2 * 0.9**2, rel=1e-12)
    a = 2.0
    res = erg.update(x_w, x_r, J, d, deceleration=a)
    step = DT * (a * DT) * np.array([1.0, 1.0]) / math.sqrt(2.0)
    np.testing.assert_allclose(res.x_w, x_w + step, rtol=0.0, atol=1e-15)
    np.testing.assert_allclose(erg.law_rate, step / DT, rtol=0.0, atol=1e-13)
    assert res.carried == 1.0


def test_branch_at_the_exact_thresholds() -> None:
    """h = 0 satisfies h >= 0; values above -tol count as satisfied, -tol itself does not."""
    erg = ExplicitReferenceGovernor(1)  # tol 1e-9
    # target on its boundary, applied infeasible: straight on, tangent off, no normal term
    assert erg.branch(np.array([0.0]), np.array([-0.5])) == ERGBranch(True, False, 0)
    # applied on its boundary, target feasible: both on
    assert erg.branch(np.array([0.5]), np.array([0.0])) == ERGBranch(True, True, 0)
    # applied exactly -tol: infeasible (tangent off)
    assert erg.branch(np.array([0.5]), np.array([-1e-9])) == ERGBranch(True, False, 0)
    # applied just above -tol: on the boundary
    assert erg.branch(np.array([0.5]), np.array([-0.5e-9])) == ERGBranch(True, True, 0)


def test_a_target_on_its_boundary_is_not_violated() -> None:
    """x_r on the boundary y <= 0 (h_r = 0): no row blocks, x_w' = (a_r + a_t)(x_r - x_w),
    including the normal part of e (x_w 5e-9 inside)."""
    erg = ExplicitReferenceGovernor(2, alpha=ALPHA, dt=DT)
    J, d = np.array([[0.0, -1.0]]), np.array([0.25])
    x_w, x_r = np.array([0.0, 0.25 - 5e-9]), np.array([1.0, 0.25])
    v, br, h_r, h_w = erg.velocity(x_w, x_r, J, d)
    assert br == ERGBranch(True, True, 0)
    np.testing.assert_allclose(v, [10.0, 10.0 * 5e-9], rtol=0.0, atol=1e-15)
    np.testing.assert_allclose(h_r, [0.0], atol=0.0)
    np.testing.assert_allclose(h_w, [5e-9], rtol=0.0, atol=1e-17)


@pytest.mark.parametrize("h0, blocks", [(5e-9, True), (1e-9 * 10.0, True), (1.05e-8, False)])
def test_the_active_band_is_ten_tol(h0: float, blocks: bool) -> None:
    """x_w at h0 inside y <= 0 and x_r = (1, 1) beyond it. A violated row blocks (its normal
    is projected out of v_t) when h_w <= 10 tol. The step then stops on the boundary at
    tau = h0 / step_y and the rest of the period slides along it at a_t (x_r - boundary)_x."""
    erg = ExplicitReferenceGovernor(2, alpha=ALPHA, dt=DT)
    J, d = np.array([[0.0, -1.0]]), np.array([0.0])
    x_w, x_r = np.array([0.0, -h0]), np.array([1.0, 1.0])
    e = x_r - x_w
    v = ALPHA * e + ALPHA * (np.array([e[0], 0.0]) if blocks else e)
    step = DT * v
    tau = h0 / step[1]
    boundary_x = tau * step[0]
    expected_x = boundary_x + (1.0 - tau) * DT * ALPHA * (1.0 - boundary_x)
    res = erg.update(x_w, x_r, J, d)
    assert res.clipped
    np.testing.assert_allclose(res.x_w, [expected_x, 0.0], rtol=0.0, atol=1e-14)


def test_velocity_from_exactly_minus_tol_takes_every_violated_row() -> None:
    """x_w with h = -tol (infeasible): C_r is every row x_r violates, the inactive one too;
    in 2-D two independent rows leave no tangent, and the normal term (alpha_n = -1, x_r
    more violated) acts along the most violated row of x_w."""
    erg = ExplicitReferenceGovernor(2, alpha=ALPHA, dt=DT)
    J, d = np.array([[-1.0, 0.0], [0.0, -1.0]]), np.array([0.0, 0.5])
    x_w, x_r = np.array([1e-9, 0.0]), np.array([2.0, 1.0])
    v, br, h_r, h_w = erg.velocity(x_w, x_r, J, d)
    assert br == ERGBranch(False, True, -1)
    np.testing.assert_allclose(h_w, [-1e-9, 0.5], rtol=0.0, atol=0.0)
    np.testing.assert_allclose(h_r, [-2.0, -0.5], rtol=0.0, atol=0.0)
    np.testing.assert_allclose(v, [-ALPHA * (2.0 - 1e-9), 0.0], rtol=0.0, atol=1e-12)


def test_an_update_from_exactly_minus_tol_is_not_clipped() -> None:
    """tol = 0.25 and x_w with h = -0.25 on x <= 0: infeasible, so the step is the law's
    whole step (it crosses the third row's boundary; a step from a feasible x_w would stop)."""
    erg = ExplicitReferenceGovernor(3, alpha=ALPHA, dt=DT, tol=0.25)
    J = np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, -1.0]])
    d = np.zeros(3)
    x_w, x_r = np.array([0.25, -1.0, 0.24]), np.array([1.0, 1.0, 1.0])
    # a_n = -1 along row 0; v_t keeps e's z (rows 0 and 1 blocking): v = (-5 * 0.75, 0, 5 * 0.76)
    res = erg.update(x_w, x_r, J, d)
    assert res.branch == ERGBranch(False, True, -1) and not res.clipped
    np.testing.assert_allclose(res.x_w, [0.25 - 0.0375, -1.0, 0.24 + 0.038], atol=1e-14)
    np.testing.assert_allclose(res.h_r, [-1.0, -1.0, 0.0], atol=1e-15)


@pytest.mark.parametrize("deceleration", [None, 1.0])
def test_the_carry_from_exactly_minus_tol_is_not_limited(deceleration) -> None:
    """x <= 0 with tol 0.25, x_w = 0.25 (h = -tol: infeasible) and x_r moving at +1: the
    carry is not cut at the boundary nor braked: x_w = 0.26, e = -0.01. Then alpha_r = 0,
    the tangent is empty (1-D, the row blocks) and alpha_n = +1 (x_w more violated):
    x_w' = 5 r r^T e = -0.05; with a deceleration 1 the law's speed is capped at a dt = 0.01."""
    erg = ExplicitReferenceGovernor(1, alpha=ALPHA, dt=DT, tol=0.25)
    J, d = np.array([[-1.0]]), np.array([0.0])
    res = erg.update(
        np.array([0.25]),
        np.array([0.25]),
        J,
        d,
        x_r_rate=np.array([1.0]),
        deceleration=deceleration,
    )
    law = -0.05 if deceleration is None else -0.01
    np.testing.assert_allclose(res.x_w, [0.26 + DT * law], rtol=0.0, atol=1e-14)
    assert res.carried == 1.0 and not res.clipped
    if deceleration is not None:
        np.testing.assert_allclose(erg.law_rate, [law], rtol=0.0, atol=1e-12)


def boundary_rows(scale: float) -> tuple[np.ndarray, np.ndarray]:
    """y >= 0 (active at the start), scale (1 - x) >= 0, and a zero row (h = 1 always)."""
    return np.array([[0.0, 1.0], [-scale, 0.0], [0.0, 0.0]]), np.array([0.0, scale, 1.0])


@pytest.mark.parametrize("scale, speed, a", [(2.0, 2.0, 2.0), (0.5, 0.5, 0.125), (1.0, 3.0, 8.0)])
def test_braking_before_a_boundary(scale: float, speed: float, a: float) -> None:
    """x_r moves at `speed` toward x = 1, 0.125 away: the carry is braked to the speed
    sqrt(2 a dist) that stops on the boundary, whatever the row's scale; the row x_w sits
    on (y >= 0) is only grazed and the zero row never brakes."""
    erg = ExplicitReferenceGovernor(2, alpha=ALPHA, dt=DT)
    J, d = boundary_rows(scale)
    x0, rate = np.array([0.875, 0.0]), np.array([speed, 0.0])
    res = erg.update(x0, x0 + DT * rate, J, d, x_r_rate=rate, deceleration=a)
    frac = min(1.0, math.sqrt(2.0 * a * 0.125) / speed)
    np.testing.assert_allclose(res.x_w, x0 + frac * DT * rate, rtol=0.0, atol=1e-13)
    assert res.carried == pytest.approx(frac, rel=1e-12)
    np.testing.assert_allclose(erg.law_rate, 0.0, atol=1e-11)
    np.testing.assert_allclose(res.h_r, J @ (x0 + DT * rate) + d, rtol=0.0, atol=1e-15)


def test_a_carry_cut_at_the_boundary_is_braked_too() -> None:
    """x_r moves at 20 toward x = 1 (0.125 away): the carry stops on the boundary (share
    0.125 / 0.2) and is braked to sqrt(2 a 0.125) over its 0.125 m: carried is the product."""
    erg = ExplicitReferenceGovernor(2, alpha=ALPHA, dt=DT)
    J, d = boundary_rows(2.0)
    x0, rate, a = np.array([0.875, 0.0]), np.array([20.0, 0.0]), 2.0
    res = erg.update(x0, np.array([1.0, 0.0]), J, d, x_r_rate=rate, deceleration=a)
    brake = math.sqrt(2.0 * a * 0.125) / (0.125 / DT)
    np.testing.assert_allclose(res.x_w, [0.875 + brake * 0.125, 0.0], rtol=0.0, atol=1e-13)
    assert res.carried == pytest.approx(0.625 * brake, rel=1e-12)
    np.testing.assert_allclose(erg.law_rate, 0.0, atol=1e-11)


def ball_projection(v: np.ndarray, u: np.ndarray, radius: float) -> np.ndarray:
    """The point of the ball of this radius about u closest to v."""
    gap = v - u
    size = float(np.hypot(*gap))
    return v if size <= radius else u + gap * (radius / size)


def test_the_law_rate_changes_by_at_most_a_dt_per_update() -> None:
    """Free space (one far row): each update's own velocity is the law's x_w' = 10 e
    projected on the ball of radius a dt about the last one; x_r turns by 90 degrees, then
    moves (the carry is not part of the law's velocity)."""
    a = 2.0
    erg = ExplicitReferenceGovernor(2, alpha=ALPHA, dt=DT)
    J, d = np.array([[-1.0, 0.0]]), np.array([100.0])
    u = np.zeros(2)
    x = np.zeros(2)
    for x_r, rate in (
        (np.array([1.0, 0.0]), None),
        (None, None),  # straight up from where x_w is
        (None, np.array([1.0, -0.5])),
    ):
        if x_r is None:
            x_r = np.array([x[0], 1.0])
        carry = np.zeros(2) if rate is None else DT * rate
        u = ball_projection(2.0 * ALPHA * (x_r - x - carry), u, a * DT)
        res = erg.update(x, x_r, J, d, x_r_rate=rate, deceleration=a)
        x = x + carry + DT * u
        np.testing.assert_allclose(res.x_w, x, rtol=0.0, atol=1e-14)
        np.testing.assert_allclose(erg.law_rate, u, rtol=0.0, atol=1e-11)
        assert res.carried == 1.0


def test_near_parallel_blocking_rows_count_as_one() -> None:
    """Two rows active at x_w and violated by x_r, 3e-7 rad apart: numerically rank one (the
    pseudo-inverse's 1e-12 cut), so v_t keeps the motion along the common boundary (y and z),
    to O(1e-7), instead of only along their exact intersection (z)."""
    erg = ExplicitReferenceGovernor(3, alpha=ALPHA, dt=DT)
    J = np.array([[-1.0, 0.0, 0.0], [-1.0, -3e-7, 0.0]])
    d = np.zeros(2)
    v, br, _, _ = erg.velocity(np.zeros(3), np.array([1.0, 0.5, 0.5]), J, d)
    assert br == ERGBranch(True, True, 0)
    np.testing.assert_allclose(v, [5.0, 5.0, 5.0], rtol=0.0, atol=1e-5)


def test_a_vanishing_row_is_not_projected_out() -> None:
    """A blocking row with |row|^2 = 1e-24 has no usable direction: v_t = e."""
    erg = ExplicitReferenceGovernor(2, alpha=ALPHA, dt=DT)
    J, d = np.array([[-1e-12, 0.0]]), np.array([0.0])
    v, br, h_r, _ = erg.velocity(np.zeros(2), np.array([1.0, 1.0]), J, d)
    assert h_r[0] < 0.0 and br == ERGBranch(True, True, 0)
    np.testing.assert_allclose(v, [10.0, 10.0], rtol=0.0, atol=1e-12)


def test_inputs_of_any_float_precision_are_computed_in_double() -> None:
    """Long-double references, rate and metric: the governor works in float64 (as it would
    on the same values given as float64) and returns float64."""
    ld = np.longdouble
    P = np.array([[2.0, 0.5], [0.5, 1.0]], dtype=ld)
    erg = ExplicitReferenceGovernor(2, alpha=ALPHA, dt=DT, P=P)
    assert erg.P.dtype == np.float64
    J, d = np.array([[-1.0, 0.0]]), np.array([100.0])
    x_w = np.array([0.5, 0.25], dtype=ld)
    x_r = np.array([1.5, -0.75], dtype=ld)
    rate = np.array([1.0, 2.0], dtype=ld)
    res = erg.update(x_w, x_r, J, d, x_r_rate=rate, deceleration=1e6)
    assert res.x_w.dtype == np.float64 and erg.law_rate.dtype == np.float64
    x = np.array([0.5, 0.25]) + DT * np.array([1.0, 2.0])
    expected = x + DT * 10.0 * (np.array([1.5, -0.75]) - x)
    np.testing.assert_allclose(res.x_w, expected, rtol=0.0, atol=1e-15)
