"""The compiled ERG update (``kernel/erg/erg_kernel.cpp``) against the Python update, its oracle
(``ExplicitReferenceGovernor(backend="python")``, whose law the closed-form and edge
tests check): the same applied reference, constraint values, Lyapunov value, branch, cut and
carried fraction, and the same law rate carried from update to update, to rounding, on
random problems that take every branch (a feasible and an infeasible start, one and several
blocking rows, the normal term either way, the cut at the boundary, the carry along a
moving reference, the brake, a weighted metric); a walk's record to rounding; and the
choice of update (``HARPY_ERG``)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import run_scenario

from harpy_control import backend
from harpy_control.erg.governor import ERG, ERG_ENV, ExplicitReferenceGovernor
from harpy_control.exceptions import ScenarioError
from harpy_control.walking.controller import WalkingController
from sim.scenario.loader import load_scenario

_ERROR = ERG.error()
needs_kernel = pytest.mark.skipif(
    _ERROR is not None, reason=f"the compiled ERG is not built here ({_ERROR})"
)


def _problem(rng: np.random.Generator, weighted: bool):
    """A random governor pair (Python, compiled) and a problem for it: rows, offsets, a
    start, a target, a rate (or none) and a deceleration (or none)."""
    dim = int(rng.integers(1, 4))
    m = int(rng.integers(0, 11))
    P = None
    if weighted:
        a = rng.normal(size=(dim, dim))
        P = a @ a.T + dim * np.eye(dim)
    options = {"dim": dim, "alpha": float(rng.uniform(1.0, 10.0)), "dt": 0.01, "P": P}
    if rng.random() < 0.3:
        options["alpha_n"] = float(rng.uniform(0.5, 5.0))
    python = ExplicitReferenceGovernor(**options, backend="python")
    compiled = ExplicitReferenceGovernor(**options, backend="compiled")
    J = rng.normal(size=(m, dim))
    if m >= 2 and rng.random() < 0.3:  # a repeated row: a rank-deficient Gram matrix
        J[1] = J[0]
    x_w = rng.normal(size=dim) * 0.1
    # offsets that make the start feasible (mostly) or not
    d = -J @ x_w + rng.uniform(-0.05 if rng.random() < 0.3 else 0.0, 0.2, size=m)
    x_r = rng.normal(size=dim)
    rate = None if rng.random() < 0.4 else rng.normal(size=dim) * rng.choice([0.0, 1.0])
    decel = None if rng.random() < 0.4 else float(rng.uniform(0.5, 20.0))
    return python, compiled, (J, d, x_w, x_r, rate, decel)


@needs_kernel
@pytest.mark.parametrize("weighted", [False, True], ids=["identity", "weighted_P"])
def test_the_compiled_update_is_the_python_update(weighted: bool) -> None:
    rng = np.random.default_rng(11 + weighted)
    seen = {"clipped": 0, "infeasible": 0, "normal+": 0, "normal-": 0, "carried<1": 0}
    for _ in range(400):
        python, compiled, (J, d, x_w, x_r, rate, decel) = _problem(rng, weighted)
        xp = xc = x_w
        for _ in range(15):  # the law rate carries over from update to update
            a = python.update(xp, x_r, J, d, x_r_rate=rate, deceleration=decel)
            b = compiled.update(xc, x_r, J, d, x_r_rate=rate, deceleration=decel)
            assert a.branch == b.branch and a.clipped == b.clipped
            for name in ("x_w", "h_r", "h_w"):
                np.testing.assert_allclose(
                    getattr(b, name), getattr(a, name), rtol=1e-11, atol=1e-12, err_msg=name
                )
            assert b.V == pytest.approx(a.V, rel=1e-11, abs=1e-12)
            assert b.carried == pytest.approx(a.carried, rel=1e-11, abs=1e-12)
            np.testing.assert_allclose(compiled.law_rate, python.law_rate, rtol=1e-10, atol=1e-10)
            seen["clipped"] += a.clipped
            seen["infeasible"] += bool(len(d)) and float(np.min(J @ xp + d)) < -1e-9
            seen["normal+"] += a.branch.alpha_n == 1
            seen["normal-"] += a.branch.alpha_n == -1
            seen["carried<1"] += a.carried < 1.0
            xp, xc = a.x_w, b.x_w
    assert min(seen.values()) > 0, seen  # every branch was taken


@needs_kernel
def test_the_compiled_update_takes_what_the_python_update_takes() -> None:
    """Integer arrays for the references, rows and offsets, and neither a rate nor a
    deceleration given (none: no brake), toward two rows: the compiled update converts them
    itself and takes the Python update's steps."""
    python = ExplicitReferenceGovernor(2, backend="python")
    compiled = ExplicitReferenceGovernor(2, backend="compiled")
    J, d = np.array([[1, 0], [0, -1]]), np.array([1, 2])  # x >= -1, y <= 2
    x_r = np.array([-3, 4])  # beyond both rows
    xp = xc = np.array([0, 0])
    for _ in range(40):
        a, b = python.update(xp, x_r, J, d), compiled.update(xc, x_r, J, d)
        np.testing.assert_allclose(b.x_w, a.x_w, rtol=1e-12, atol=1e-12)
        xp, xc = a.x_w, b.x_w
    np.testing.assert_allclose(xp, [-1.0, 2.0], atol=1e-3)  # it came to rest on both rows


def _walker(**options):
    """A walking controller with the compiled ERG, reset on ``walk``'s first state."""
    params = load_scenario("walk").controllers[0].params
    walking = WalkingController(backend="compiled", **dict(params, erg=True, **options))
    assert run_scenario("walk", 0.01, [walking])[0].status == "ok"
    return walking


@needs_kernel
@pytest.mark.parametrize(
    "options",
    [{}, {"thrust_budget": 8.0}, {"thrust_from": "feedforward"}],
    ids=["defaults", "thrust_budget", "feedforward"],
)
def test_the_compiled_constraint_rows_are_the_python_rows(options) -> None:
    """The walking controller's rows for the governor (its foot-force model: the VLIP's
    leg-force Jacobian, each leg's joint-PD stiffness, the double-support load transfer;
    then each support foot's friction pyramid and minimum load) from random states, both
    feet in support or one, with and without their load rows, a leg with no Jacobian yet
    and a singular one (the pseudo-inverse), and the thrust budget binding or not."""
    walking = _walker(**options)
    assert walking._rows_kernel is not None
    rng = np.random.default_rng(5)
    kinds = set()
    for n in range(300):
        p_b = np.array([0.0, 0.0, 0.55]) + rng.normal(scale=0.05, size=3)
        v_b, v_r, a_r = (rng.normal(scale=0.5, size=3) for _ in range(3))
        x_w = p_b + rng.normal(scale=0.05, size=3)
        pivot = np.array([rng.normal(scale=0.1), rng.normal(scale=0.05), 0.0])
        share = rng.dirichlet([1.0, 1.0])
        support = rng.random(2) < 0.7
        carrying = support & (rng.random(2) < 0.7)
        mus = rng.uniform(0.3, 1.0, size=2)
        walking.leg_rotation = (
            pin.Quaternion(*rng.normal(scale=[0.1, 0.1, 0.1, 1.0])).normalized().toRotationMatrix()
        )
        walking.feet_now = np.array(
            [[rng.normal(scale=0.1), 0.08, 0.0], [rng.normal(scale=0.1), -0.08, 0.0]]
        )
        walking.feet_force_now = rng.normal(scale=[3.0, 3.0, 20.0], size=(2, 3))
        walking.leg_jacobians = [rng.normal(scale=0.3, size=(3, 3)) for _ in range(2)]
        if n % 7 == 0:
            walking.leg_jacobians[n % 2] = None
        if n % 11 == 0 and walking.leg_jacobians[1] is not None:  # singular: pseudo-inverse
            walking.leg_jacobians[1][2] = 0.0
        args = (p_b, v_b, pivot, x_w, v_r, a_r, share, support, carrying, mus)
        J, d = walking._constraint_rows(*args)
        J_py, d_py = walking._constraint_rows_python(*args)
        scale = max(1.0, float(np.abs(J_py).max(initial=0.0)))
        np.testing.assert_allclose(J, J_py, rtol=1e-10, atol=1e-10 * scale)
        np.testing.assert_allclose(d, d_py, rtol=1e-10, atol=1e-10 * scale)
        kinds.add((int(support.sum()), int(carrying.sum())))
    assert {(2, 2), (2, 1), (1, 1), (1, 0), (0, 0)} <= kinds


@needs_kernel
def test_the_law_rate_reads_and_sets_through_the_compiled_update() -> None:
    erg = ExplicitReferenceGovernor(2, backend="compiled")
    assert erg.compiled
    np.testing.assert_array_equal(erg.law_rate, [0.0, 0.0])
    erg.law_rate = np.array([0.5, -1.0])
    np.testing.assert_array_equal(erg.law_rate, [0.5, -1.0])


@needs_kernel
def test_a_walk_with_the_erg_records_the_same_to_rounding(monkeypatch) -> None:
    """The first 2 s of ``erg_stress`` (the walking stack with the governor on, through
    its stand and first steps) on either update: the applied reference and the state agree
    to rounding's growth over the run."""
    records = []
    for choice in ("python", "compiled"):
        monkeypatch.setenv(ERG_ENV, choice)
        records.append(run_scenario("erg_stress", 2.0)[0])
    python, compiled = records
    assert python.status == compiled.status == "ok"
    assert np.isfinite(python.signals["x_w"]).all()
    np.testing.assert_allclose(compiled.signals["x_w"], python.signals["x_w"], atol=1e-9)
    np.testing.assert_allclose(compiled["q"], python["q"], atol=1e-8)
    np.testing.assert_array_equal(compiled.signals["erg_branch"], python.signals["erg_branch"])


@needs_kernel
def test_harpy_erg_chooses_the_update(monkeypatch) -> None:
    monkeypatch.delenv(ERG_ENV, raising=False)
    assert ExplicitReferenceGovernor(3).compiled
    monkeypatch.setenv(ERG_ENV, "python")
    assert not ExplicitReferenceGovernor(3).compiled
    assert ExplicitReferenceGovernor(3, backend="compiled").compiled
    monkeypatch.setenv(ERG_ENV, "cuda")
    with pytest.raises(ScenarioError, match="HARPY_ERG.*'cuda'.*expected 'python'"):
        ExplicitReferenceGovernor(3)


def test_without_the_module_the_python_update_runs(monkeypatch, capsys) -> None:
    monkeypatch.setattr(ERG, "_load", lambda: None)
    monkeypatch.setattr(ERG, "_error", "No module named 'harpy_control.erg._harpy_erg'")
    monkeypatch.delenv("HARPY_ERG", raising=False)
    monkeypatch.setattr(backend, "_TOLD", set())  # nothing said yet in this process
    erg = ExplicitReferenceGovernor(1, backend="auto")
    notice = capsys.readouterr().err.splitlines()  # one line, naming the twin
    assert len(notice) == 1 and "compiled ERG update unavailable" in notice[0]
    assert "Python path" in notice[0]
    ExplicitReferenceGovernor(1, backend="auto")
    assert capsys.readouterr().err == ""  # said once
    assert not erg.compiled
    step = erg.update(np.zeros(1), np.ones(1), np.array([[-1.0]]), np.array([0.5]))
    np.testing.assert_allclose(step.x_w, [0.1])  # (5 + 5) /s over 10 ms toward 1: not cut
    expected = "backend=compiled, but the compiled ERG update does not load: .*_harpy_erg"
    with pytest.raises(ScenarioError, match=expected) as error:
        ExplicitReferenceGovernor(1, backend="compiled")
    assert "\n" not in str(error.value)


@needs_kernel
def test_rows_of_the_wrong_shape_are_refused_as_in_python() -> None:
    """``J`` given transposed (the same number of entries) is an error on both updates,
    not rows read the wrong way round."""
    J, d = np.ones((3, 2)), np.zeros(2)  # two offsets, rows of 3 for a 2-D reference
    for choice in ("python", "compiled"):
        erg = ExplicitReferenceGovernor(3, backend=choice)
        with pytest.raises(ValueError):
            erg.update(np.zeros(3), np.ones(3), J, d)
