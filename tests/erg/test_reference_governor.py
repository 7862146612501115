"""The generic ERG: convergence, V, feasibility, every switching branch; against ProxQP."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from harpy_control.erg.governor import ERGBranch, ExplicitReferenceGovernor


def run(erg, x_w, x_r, J, d, steps):
    trace = []
    for _ in range(steps):
        res = erg.update(x_w, x_r, J, d)
        x_w = res.x_w
        trace.append(res)
    return x_w, trace


def projection(x_r, J, d, P):
    """min (x_r - x)^T P (x_r - x)  s.t.  J x + d >= 0, by ProxQP through qpsolvers."""
    return qpsolvers.solve_qp(P, -P @ x_r, G=-J, h=d, solver="proxqp", eps_abs=1e-10)


def test_feasible_target_is_reached_and_V_never_increases() -> None:
    erg = ExplicitReferenceGovernor(3, alpha=5.0, dt=0.01)
    J = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
    d = np.array([1.0, 2.0])
    x_w = np.array([0.0, 0.0, 0.0])
    x_r = np.array([0.5, 0.3, -0.2])
    x, trace = run(erg, x_w, x_r, J, d, 400)
    V = [t.V for t in trace]
    assert all(b <= a + 1e-15 for a, b in zip(V, V[1:], strict=False))
    np.testing.assert_allclose(x, x_r, atol=1e-6)
    assert min(t.h_w.min() for t in trace) >= 0.0


@pytest.mark.parametrize("P", [np.eye(2), np.diag([1.0, 4.0]), np.array([[2.0, 0.5], [0.5, 1.0]])])
def test_infeasible_target_converges_to_the_constrained_minimiser(P) -> None:
    """One half-plane: x_w slides along the boundary to the P-projection of x_r (ProxQP's
    solution to 1e-6) and h_w never goes below -1e-12."""
    erg = ExplicitReferenceGovernor(2, alpha=5.0, dt=0.01, P=P)
    J = np.array([[-1.0, -0.5]])  # x + 0.5 y <= 1
    d = np.array([1.0])
    x_r = np.array([2.0, 1.5])
    x, trace = run(erg, np.zeros(2), x_r, J, d, 1500)
    expected = projection(x_r, J, d, P)
    np.testing.assert_allclose(x, expected, atol=1e-6)
    assert min(t.h_w.min() for t in trace) >= -1e-12
    V = [t.V for t in trace]
    assert all(b <= a + 1e-12 for a, b in zip(V, V[1:], strict=False))


def test_infeasible_target_in_a_corner_matches_proxqp() -> None:
    """Two constraints violated at once (a friction-pyramid-like corner)."""
    erg = ExplicitReferenceGovernor(3, alpha=5.0, dt=0.01)
    mu = 0.6
    J = np.array([[-1.0, 0.0, mu], [0.0, -1.0, mu], [0.0, 0.0, 1.0]])  # |x| <= mu z etc.
    d = np.array([0.0, 0.0, -1.0])  # and z >= 1
    x_r = np.array([3.0, 2.0, 2.0])
    x0 = np.array([0.0, 0.0, 2.0])
    x, trace = run(erg, x0, x_r, J, d, 3000)
    np.testing.assert_allclose(x, projection(x_r, J, d, np.eye(3)), atol=1e-6)
    assert min(t.h_w.min() for t in trace) >= -1e-12


def test_an_infeasible_start_is_driven_back_to_the_boundary() -> None:
    erg = ExplicitReferenceGovernor(2, alpha=5.0, dt=0.01)
    J = np.array([[-1.0, 0.0]])  # x <= 1
    d = np.array([1.0])
    x_r = np.array([3.0, 1.0])  # more violated than the start: branch alpha_n = -1
    x, trace = run(erg, np.array([2.0, 0.0]), x_r, J, d, 2000)
    np.testing.assert_allclose(x, [1.0, 1.0], atol=1e-4)
    assert trace[0].branch == ERGBranch(alpha_r=False, alpha_t=True, alpha_n=-1)


def test_every_branch_of_the_switching_law() -> None:
    erg = ExplicitReferenceGovernor(1)
    pos, neg = np.array([0.5]), np.array([-0.5])
    more_neg = np.array([-1.0])
    # both feasible: straight and tangent on, no normal term
    assert erg.branch(pos, pos) == ERGBranch(True, True, 0)
    # target feasible, applied infeasible: straight on, tangent off
    assert erg.branch(pos, neg) == ERGBranch(True, False, 0)
    # target infeasible, applied feasible: straight and tangent on
    assert erg.branch(neg, pos) == ERGBranch(True, True, 0)
    # both infeasible, applied at least as violated: alpha_n = +alpha_n
    assert erg.branch(neg, more_neg) == ERGBranch(False, True, 1)
    assert erg.branch(neg, neg) == ERGBranch(False, True, 1)
    # both infeasible, target more violated: alpha_n = -alpha_n
    assert erg.branch(more_neg, neg) == ERGBranch(False, True, -1)
    codes = {erg.branch(a, b).code for a in (pos, neg, more_neg) for b in (pos, neg, more_neg)}
    assert len(codes) == 4  # the four distinct branches, each reached above


def test_the_plus_normal_branch_moves_toward_feasibility() -> None:
    """alpha_n = +alpha_n (applied more violated than target): the normal term increases h_w."""
    erg = ExplicitReferenceGovernor(2, alpha=5.0, dt=0.01)
    J = np.array([[-1.0, 0.0]])
    d = np.array([1.0])
    x_r = np.array([1.5, 0.0])
    x_w = np.array([2.5, 0.0])
    v, br, h_r, h_w = erg.velocity(x_w, x_r, J, d)
    assert br == ERGBranch(False, True, 1)
    assert float(J[0] @ v) > 0.0


def plain_update(erg, x_w, x_r, J, d, x_r_rate=None):
    """The ERG step written plainly, numpy throughout and the projector formed as a matrix
    (the algorithm as first written): ``(x_w, branch, clipped)``."""
    dim, tol, dt = len(x_w), erg.tol, erg.dt
    P_inv, eye = np.linalg.inv(erg.P), np.eye(dim)

    def fraction(h, step):
        rate = J @ step
        moving = rate < -tol * np.linalg.norm(step)
        return max(0.0, float(np.min(-h[moving] / rate[moving], initial=1.0)))

    def projector(h_r, h_w):
        blocking = h_r < 0.0
        if h_w.size and h_w.min() > -tol:
            blocking &= h_w <= 10.0 * tol
        rows = J[blocking]
        pa = P_inv @ rows.T
        gram = rows @ pa
        if len(rows) == 0 or (len(rows) == 1 and gram[0, 0] <= 1e-24):
            return eye
        return eye - pa @ np.linalg.pinv(gram, rcond=1e-12, hermitian=True) @ rows

    if x_r_rate is not None and np.any(x_r_rate):
        carry = dt * x_r_rate
        h = J @ x_w + d
        if h.size and h.min() > -tol:
            carry = fraction(np.maximum(h, 0.0), carry) * carry
        x_w = x_w + carry
    h_r, h_w = J @ x_r + d, J @ x_w + d
    br = erg.branch(h_r, h_w)
    e = x_r - x_w
    v = np.zeros(dim)
    if br.alpha_r:
        v += erg.alpha_r * e
    if br.alpha_t:
        v += erg.alpha_t * projector(h_r, h_w) @ e
    if br.alpha_n:  # the first row within tol of the least
        k = int(np.flatnonzero(h_w <= h_w.min() + tol)[0])
        row = J[k] / np.linalg.norm(J[k])
        v += br.alpha_n * erg.alpha_n * row * (row @ e)
    step = dt * v
    new, clipped = x_w + step, False
    if h_w.size and h_w.min() > -tol:
        h_w = np.maximum(h_w, 0.0)
        tau = fraction(h_w, step)
        if tau < 1.0:
            clipped = True
            boundary = x_w + tau * step
            h_b = np.maximum(h_w + tau * J @ step, 0.0)
            rest = (1.0 - tau) * dt * erg.alpha_t * projector(h_r, h_b) @ (x_r - boundary)
            new = boundary + fraction(h_b, rest) * rest
    return new, br, clipped


def test_update_equals_the_plain_algorithm_on_random_constraints() -> None:
    """Random polyhedra (rows active at x_w, parallel rows, infeasible starts), metrics and
    moving references, each followed for a few steps so that x_w reaches edges and corners:
    the update gives the plain algorithm's x_w (1e-12), branch and clipping."""
    rng = np.random.default_rng(7)
    seen_branches, seen_clipped = set(), set()
    for case in range(400):
        dim = int(rng.integers(2, 4))
        m = int(rng.integers(1, 11))
        J = rng.normal(size=(m, dim))
        if m > 2 and case % 3 == 0:  # a rank-deficient blocking set
            J[1] = rng.uniform(0.5, 2.0) * J[0]
        x_w = rng.normal(size=dim)
        slack = rng.choice([0.0, 0.0, 0.2, 1.0, -0.3], size=m)
        d = slack - J @ x_w  # the rows with slack 0 active at x_w
        x_r = x_w + rng.normal(scale=float(rng.choice([0.1, 1.0, 5.0])), size=dim)
        L = rng.normal(size=(dim, dim))
        P = np.eye(dim) if case % 2 else L @ L.T + 0.5 * np.eye(dim)
        rate = rng.normal(size=dim) if case % 4 == 1 else None
        erg = ExplicitReferenceGovernor(dim, alpha=5.0, dt=0.02, P=P, alpha_n=3.0)
        for _ in range(15):
            res = erg.update(x_w, x_r, J, d, x_r_rate=rate)
            expected, br, clipped = plain_update(erg, x_w, x_r, J, d, rate)
            np.testing.assert_allclose(res.x_w, expected, rtol=0.0, atol=1e-12)
            assert res.branch == br and res.clipped == clipped
            np.testing.assert_allclose(res.h_w, J @ res.x_w + d, rtol=0.0, atol=1e-12)
            assert res.V == pytest.approx(erg.lyapunov(x_r, res.x_w), rel=1e-12)
            seen_branches.add(br.code)
            seen_clipped.add(clipped)
            x_w = expected
    assert len(seen_branches) == 4 and seen_clipped == {False, True}


def test_governor_gains_and_metric_by_hand() -> None:
    """Each gain defaults to ``alpha``; ``P`` weighs the Lyapunov function ``e^T P e``; a
    ``P`` that is not positive definite, or not of the reference's size, is refused."""
    from harpy_control.erg.governor import ExplicitReferenceGovernor

    erg = ExplicitReferenceGovernor(2, alpha=3.0, alpha_t=7.0)
    assert (erg.alpha_r, erg.alpha_t, erg.alpha_n) == (3.0, 7.0, 3.0)
    assert ExplicitReferenceGovernor(2, alpha_r=1.5, alpha_n=2.5).alpha_r == 1.5
    e = np.array([0.3, -0.4])
    assert erg.lyapunov(e, np.zeros(2)) == pytest.approx(0.25)
    P = np.array([[2.0, 0.5], [0.5, 1.0]])
    weighted = ExplicitReferenceGovernor(2, P=P)
    assert weighted.lyapunov(e, np.zeros(2)) == pytest.approx(2 * 0.09 - 2 * 0.5 * 0.12 + 0.16)
    for bad in (np.array([[1.0, 2.0], [2.0, 1.0]]), np.zeros((2, 2)), np.eye(3)):
        with pytest.raises(ValueError, match="P must be a symmetric positive-definite"):
            ExplicitReferenceGovernor(2, P=bad)
