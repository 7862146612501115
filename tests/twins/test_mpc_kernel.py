"""The compiled MPC tick (``kernel/mpc/mpc_kernel.cpp``) against the Python tick, its oracle: the
linearisation, the error map, the targets and the condensed QP to rounding, the ProxQP plan
to the solver's accuracy, the same statuses and fallbacks, the same closed-loop flight; and
the choice of tick (``HARPY_MPC``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_flight_mpc import KNEE, fly, hover_state

from harpy_control import RobotModel, backend
from harpy_control.exceptions import ScenarioError
from harpy_control.flight import mpc as flight_mpc
from harpy_control.flight.jump_planner import FlightReference
from harpy_control.flight.mpc import BallisticReference, FlightMPC
from harpy_control.flight.two_body_model import TwoBodyModel

_ERROR = flight_mpc.MPC.error()
needs_kernel = pytest.mark.skipif(
    _ERROR is not None, reason=f"the compiled MPC tick is not built here ({_ERROR})"
)


@pytest.fixture(scope="module")
def model() -> TwoBodyModel:
    return TwoBodyModel.from_robot(RobotModel.load(), KNEE)


def pair(model: TwoBodyModel, **options) -> tuple[FlightMPC, FlightMPC]:
    """The same MPC twice: the Python tick and the compiled one."""
    python = FlightMPC(model, backend="python", **options)
    compiled = FlightMPC(model, backend="compiled", **options)
    assert not python.compiled and compiled.compiled
    return python, compiled


def random_ticks(mpc: FlightMPC, model: TwoBodyModel, count: int, seed: int):
    """States about the hover (large angles, rates), inputs about the weight, and the
    horizon of a jump's reference at a random time (take-off, ballistic and landing: the
    targets tilt, or do not)."""
    rng = np.random.default_rng(seed)
    x0, u0 = mpc.hover_state(height=0.7)
    reference = FlightReference(tuple(model.com(x0[:4])), 0.9, 0.8)
    for _ in range(count):
        x = x0 + rng.normal(scale=(0.1, 0.1, 0.4, 0.4, 0.8, 0.8, 2.0, 2.0))
        u = u0 + rng.normal(scale=(3.0, 5.0, 1.0))
        t = float(rng.uniform(0.0, reference.duration))
        yield x, u, reference.horizon(t, mpc.dt, mpc.N)


def relative(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference relative to the largest entry of ``b``."""
    return float(np.abs(np.asarray(a) - b).max() / np.abs(b).max())


@needs_kernel
def test_linearisation_and_error_map_equal_the_python_ones(model) -> None:
    python, compiled = pair(model)
    for x, u, _ in random_ticks(python, model, 40, seed=1):
        F, Bd = python._affine_model(x, u)
        Fc, Bdc = compiled.kernel.linearise(x, u)
        assert relative(Fc, F) < 1e-12 and relative(Bdc, Bd) < 1e-12
        E, e0 = python.error_map(x)
        np.testing.assert_allclose(
            compiled.kernel.error_map(x), np.column_stack((E, e0)), rtol=0, atol=1e-12
        )


@needs_kernel
def test_targets_equal_the_python_ones(model) -> None:
    """With the accelerations (the attitude tilts with them) and without."""
    python, compiled = pair(model)
    for _, _, (c, v, a) in random_ticks(python, model, 20, seed=2):
        np.testing.assert_allclose(compiled.kernel.targets(c, v, a), python.targets(c, v, a),
                                   rtol=1e-13, atol=1e-12)  # fmt: skip
        np.testing.assert_array_equal(compiled.kernel.targets(c, v, None), python.targets(c, v))


@pytest.mark.parametrize("horizon", [1, 2, 3, 5, 10, 13])
@needs_kernel
def test_condensed_qp_equals_the_python_one(model, horizon: int) -> None:
    """H and g, unit-scaled, to 1e-12 of their largest entries; the horizons exercise every
    pattern of the Python's doubling and of the compiled block sums (the terminal row
    alone, one row before it, ...)."""
    python, compiled = pair(model, horizon=horizon)
    for x, u, reference in random_ticks(python, model, 10, seed=3 + horizon):
        python.step(x, u, reference)
        H, g = python.qp_matrices()
        Hc, gc = compiled.kernel.condense(x, u, *reference)
        assert relative(Hc, H) < 1e-12 and relative(gc, g) < 1e-12
        assert np.array_equal(Hc, Hc.T)
        # without the accelerations
        python.step(x, u, reference[:2])
        H, g = python.qp_matrices()
        Hc, gc = compiled.kernel.condense(x, u, *reference[:2])
        assert relative(Hc, H) < 1e-12 and relative(gc, g) < 1e-12


@needs_kernel
def test_the_compiled_tick_plans_what_the_python_tick_plans(model) -> None:
    """Tick after tick on the same MPC (each warm-started from its shifted plan), every QP
    to ProxQP: the same status, the plan to the solver's accuracy, the QP of the tick's
    state as the Python's (the hot start's agreement: tests/flight/test_mpc_hot_start.py)."""
    python, compiled = pair(model, hot_start=False)
    for x, u, reference in random_ticks(python, model, 30, seed=4):
        ours, theirs = compiled.step(x, u, reference), python.step(x, u, reference)
        assert ours.status == theirs.status == "solved"
        assert not ours.hot and not theirs.hot
        np.testing.assert_allclose(ours.plan, theirs.plan, rtol=0, atol=1e-8)
        np.testing.assert_array_equal(ours.u, ours.plan[0])
        assert not ours.plan.flags.writeable and ours.solve_us > 0.0
        assert ours.u.flags.writeable and not np.shares_memory(ours.u, ours.plan)
        assert relative(compiled.qp_matrices()[0], python.qp_matrices()[0]) < 1e-12
    assert np.abs(ours.plan).max() > 1.0  # plans that do something


@pytest.mark.parametrize("horizon", [21, 22, 30])
@needs_kernel
def test_long_horizons_factor_alike(model, horizon: int) -> None:
    """The polish factors H_ff with its compact Cholesky up to 64 inputs (horizon 21) and
    with Eigen's blocked LLT above: either way the hot ticks of a flight plan what the
    Python tick plans, with a loose box and with one whose bounds the flight takes."""
    for u_max in ((25.0, 75.0, 20.0), (6.0, 45.0, 3.0)):
        python, compiled = pair(model, horizon=horizon, u_max=u_max, deadline_us=math.inf)
        x = hover_state(python)
        ref = BallisticReference(tuple(model.com(x[:4])), 0.9, 0.8)
        u = np.array([0.0, model.gravity * (model.m1 + model.m2), 0.0])
        hot = 0
        for i in range(40):
            horizon_ref = ref.horizon(i * python.dt, python.dt, python.N)
            ours, theirs = compiled.step(x, u, horizon_ref), python.step(x, u, horizon_ref)
            assert ours.status == theirs.status == "solved" and ours.hot == theirs.hot
            np.testing.assert_allclose(ours.plan, theirs.plan, rtol=0, atol=1e-8)
            hot += ours.hot
            u = theirs.u
            for _ in range(round(python.dt / 5e-4)):
                x = model.rk4_step(x, u, 5e-4)
        assert hot > 10  # more than a quarter of the ticks: the polish plans them, not ProxQP


@needs_kernel
def test_a_spent_budget_takes_the_same_fallback(model) -> None:
    """One iteration: both ticks fail alike and apply the shifted previous plan (set by
    hand, as the Python test does), with the same status."""
    python, compiled = pair(model, max_iter=1, hot_start=False)
    previous = np.tile([1.0, 40.0, 0.0], (python.N, 1)) + np.arange(python.N)[:, None]
    results = []
    for mpc in (python, compiled):
        mpc.plan = previous
        x, u, reference = next(random_ticks(mpc, model, 1, seed=5))
        results.append(mpc.step(x, u, reference))
    theirs, ours = results
    assert ours.status == theirs.status
    assert "MAX_ITER" in ours.status and ours.status.startswith("failed")
    np.testing.assert_array_equal(ours.plan, theirs.plan)
    np.testing.assert_array_equal(ours.u, [2.0, 41.0, 1.0])
    np.testing.assert_array_equal(ours.plan[-1], ours.plan[-2])


@needs_kernel
def test_a_non_finite_state_takes_the_same_fallback(model) -> None:
    """A state with a NaN rate: no plan from the solver on either path, the shifted
    previous plan applied, the same status."""
    python, compiled = pair(model)
    results = []
    for mpc in (python, compiled):
        x, u, reference = next(random_ticks(mpc, model, 1, seed=6))
        mpc.step(x, u, reference)  # a plan to fall back on
        planned = mpc.plan.copy()
        x = x.copy()
        x[7] = math.nan
        res = mpc.step(x, u, reference)
        assert res.status.startswith("failed")
        np.testing.assert_array_equal(res.plan[:-1], planned[1:])
        results.append(res)
    assert results[0].status == results[1].status
    np.testing.assert_allclose(results[0].plan, results[1].plan, rtol=0, atol=1e-8)


@needs_kernel
def test_the_compiled_tick_flies_the_jump_as_the_python_tick(model) -> None:
    """The whole ballistic jump in closed loop on the nonlinear two-body model (the flight
    of tests/flight/test_flight_mpc.py), twice with a reset between: every solve succeeds and the
    CoM errors agree to 1e-9 m tick by tick (the plans differ by the solver's accuracy)."""
    python, compiled = pair(model, deadline_us=math.inf)
    for _ in range(2):
        flown = []
        for mpc in (python, compiled):
            mpc.reset()
            errors, states, statuses = fly(mpc, hover_state(mpc), 0.9, 0.8)
            assert set(statuses) == {"solved"}
            flown.append((errors, states))
        (errors, states), (errors_c, states_c) = flown
        np.testing.assert_allclose(errors_c, errors, rtol=0, atol=1e-9)
        np.testing.assert_allclose(states_c, states, rtol=0, atol=1e-8)
        rms = float(np.sqrt(np.mean(errors**2)))
        assert abs(float(np.sqrt(np.mean(errors_c**2))) - rms) < 1e-9 and rms < 0.005


@needs_kernel
def test_references_as_lists_or_a_callable(model) -> None:
    python, compiled = pair(model)
    x, u, (c, v, a) = next(random_ticks(python, model, 1, seed=7))
    theirs = python.step(x, u, (c, v, a))
    ours = compiled.step(list(x), u.tolist(), (c.tolist(), v.tolist(), a.tolist()))
    np.testing.assert_allclose(ours.plan, theirs.plan, rtol=0, atol=1e-8)
    for mpc in (python, compiled):
        mpc.reset()
    rows = list(zip(c, v, strict=True))
    ours = compiled.step(x, u, lambda k: rows[k - 1])
    theirs = python.step(x, u, lambda k: rows[k - 1])
    np.testing.assert_allclose(ours.plan, theirs.plan, rtol=0, atol=1e-8)


class _Subclass(np.ndarray):
    """A numpy array of another type: read through the buffer protocol, not numpy's fields."""


@needs_kernel
def test_the_tick_reads_every_kind_of_float64_array_alike(model) -> None:
    """The kernel reads a plain C-ordered float64 numpy array from its fields (where built
    with numpy's headers) and anything else through the buffer protocol: a column slice
    (strided, copied into C order), a subclass, a memoryview. Each gives the same plan bit
    for bit. A byte-swapped array is refused, not misread (FlightMPC converts it and asks
    again). The plan comes back read-only, ``u`` as a writable copy of its first row."""
    mpc = FlightMPC(model, backend="compiled")
    kernel = mpc.kernel
    x, u, (c, v, a) = next(random_ticks(mpc, model, 1, seed=11))

    def tick(*inputs) -> tuple[np.ndarray, np.ndarray]:
        kernel.reset()
        plan, first, ok, _, _, _ = kernel.step(*inputs)
        assert ok
        return plan, first

    plain, first = tick(x, u, c, v, a)
    assert plain.shape == (mpc.N, 3) and plain.dtype == np.float64
    assert not plain.flags.writeable and first.flags.writeable
    np.testing.assert_array_equal(first, plain[0])
    first[:] = 0.0  # its own copy
    assert np.abs(plain[0]).max() > 0.0
    strided = np.stack([x, -x], axis=1)[:, 0]
    assert not strided.flags.c_contiguous
    for inputs in (
        (strided, u, c, v, a),
        (x.view(_Subclass), u, c, v, a.view(_Subclass)),
        (memoryview(x), memoryview(u), c, v, a),
    ):
        assert np.array_equal(tick(*inputs)[0], plain)
    swapped = [arr.astype(arr.dtype.newbyteorder()) for arr in (c, v)]
    assert not swapped[0].dtype.isnative
    with pytest.raises(TypeError, match=f"c_ref is not {2 * mpc.N} float64 entries"):
        tick(x, u, *swapped, a)
    with pytest.raises(TypeError, match="x is not 8 float64 entries"):
        tick(x[:7], u, c, v, a)
    mpc.reset()
    assert np.array_equal(mpc.step(x, u, (*swapped, a)).plan, plain)


@needs_kernel
def test_qp_matrices_before_a_tick_is_an_error(model) -> None:
    with pytest.raises(RuntimeError, match="no tick has run yet"):
        FlightMPC(model, backend="compiled").qp_matrices()


@needs_kernel
def test_harpy_mpc_chooses_the_tick(model, monkeypatch) -> None:
    """``HARPY_MPC``: compiled by default where built, ``python`` forces the Python tick;
    another solver than ProxQP always runs the Python tick; the argument wins over the
    variable."""
    monkeypatch.delenv(flight_mpc.MPC_ENV, raising=False)
    assert FlightMPC(model).compiled
    monkeypatch.setenv(flight_mpc.MPC_ENV, "python")
    assert not FlightMPC(model).compiled
    assert FlightMPC(model, backend="compiled").compiled
    monkeypatch.setenv(flight_mpc.MPC_ENV, "Compiled")
    assert FlightMPC(model).compiled
    assert not FlightMPC(model, solver="daqp").compiled
    monkeypatch.setenv(flight_mpc.MPC_ENV, "fortran")
    with pytest.raises(ScenarioError, match="HARPY_MPC.*'fortran'.*expected 'python'"):
        FlightMPC(model)


def test_without_the_module_the_python_tick_runs(model, monkeypatch, capsys) -> None:
    """Where the module is not built: ``auto`` runs the Python tick with one line on stderr
    that says so, and ``compiled`` is a one-line error that says why."""
    monkeypatch.setattr(flight_mpc.MPC, "_load", lambda: None)
    missing = "No module named 'harpy_control.flight._harpy_mpc'"
    monkeypatch.setattr(flight_mpc.MPC, "_error", missing)
    monkeypatch.delenv("HARPY_MPC", raising=False)
    monkeypatch.setattr(backend, "_TOLD", set())  # nothing said yet in this process
    mpc = FlightMPC(model, backend="auto")
    notice = capsys.readouterr().err.splitlines()  # one line, naming the twin
    assert len(notice) == 1 and "compiled MPC tick unavailable" in notice[0]
    assert "Python path" in notice[0]
    FlightMPC(model, backend="auto")
    assert capsys.readouterr().err == ""  # said once
    assert not mpc.compiled and mpc.kernel is None
    expected = "backend=compiled, but the compiled MPC tick does not load: .*_harpy_mpc"
    with pytest.raises(ScenarioError, match=expected) as error:
        FlightMPC(model, backend="compiled")
    assert "\n" not in str(error.value)


@needs_kernel
def test_the_bound_tick_is_step_without_the_dispatch(model) -> None:
    """``bound_step()`` is the kernel's step as a builtin, ``tick(x, u_prev, (c, v[, a]))``,
    which FlightMPC calls: bit for bit step's plan, its errors by name, the reference as
    the tuple FlightMPC is given; it keeps its kernel alive."""
    mpc = FlightMPC(model, backend="compiled")
    kernel = mpc.kernel
    tick = kernel.bound_step()
    ticks = list(random_ticks(mpc, model, 6, seed=12))
    for x, u, reference in ticks:
        for ref in (reference, reference[:2], (*reference[:2], None)):
            mpc.reset()  # the same previous plan (zeros), ProxQP set up afresh
            plan, first, ok, code, _, hot = kernel.step(x, u, *ref)
            mpc.reset()
            plan_b, first_b, ok_b, code_b, _, hot_b = tick(x, u, ref)
            assert np.array_equal(plan_b, plan) and np.array_equal(first_b, first)
            assert (ok_b, code_b, hot_b) == (ok, code, hot)
    x, u, reference = ticks[0]
    with pytest.raises(TypeError, match=r"\(x, u_prev, \(c_ref, v_ref\[, a_ref\]\)\) expected"):
        tick(x, u, *reference)  # the reference spread, as step takes it
    with pytest.raises(TypeError, match="expected"):
        tick(x, u, list(reference))
    with pytest.raises(TypeError, match="expected"):
        tick(x, u, reference[:1])
    with pytest.raises(TypeError, match="x is not 8 float64 entries"):
        tick(x[:7], u, reference)
    with pytest.raises(TypeError, match="u_prev is not a float64 array"):
        tick(x, [1, 2, 3], reference)
    # FlightMPC.step converts what the builtin refuses, once
    mpc.reset()
    expected = tick(x, u, reference)[0]
    for as_given in (list(reference), [r.tolist() for r in reference]):
        mpc.reset()
        assert np.array_equal(mpc.step(x.tolist(), list(u), as_given).plan, expected)
    del mpc, kernel
    assert tick(x, u, reference)[2]  # the builtin holds its kernel


@needs_kernel
def test_an_input_cost_of_any_band_enters_the_hessian(model) -> None:
    """The kernel keeps the input-change cost's blocks up to its last nonzero block
    diagonal: a cost coupling the first and last inputs of the horizon (the widest band)
    enters H exactly there, times H's unit scale, and nowhere else (its diagonal, hence
    the scale and g, unchanged). Read back after a tick (the hot start has written H's
    lower triangle only): whole and symmetric."""
    mpc = FlightMPC(model, backend="compiled")
    hessian, gradient = mpc.condensing.input_change_cost
    n = hessian.shape[0]
    far = np.zeros_like(hessian)
    far[n - 3 :, :3] = [[0.5, 0.1, 0.0], [0.2, -0.3, 0.1], [0.0, 0.4, 0.2]]
    far += far.T
    module = flight_mpc.MPC.load("compiled")

    def kernel_with(cost: np.ndarray):
        class Costs:
            input_change_cost = (cost, gradient)

        other = FlightMPC(model, backend="python")
        other.condensing = Costs()  # type: ignore[assignment]
        return other._compiled(module)

    plain, wide = kernel_with(hessian), kernel_with(hessian + far)
    x, u, reference = next(random_ticks(mpc, model, 1, seed=13))
    H, g = plain.condense(x, u, *reference)
    H_wide, g_wide = wide.condense(x, u, *reference)
    np.testing.assert_array_equal(g_wide, g)
    changed = H_wide != H
    assert np.array_equal(changed, far != 0.0)
    ratio = (H_wide - H)[changed] / far[changed]
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)
    # H's scale: the kernel's H is 1/2 the unit-scaled Hessian; the Python tick's agrees
    python = FlightMPC(model, backend="python")
    python.step(x, u, reference)
    np.testing.assert_allclose(H, python.qp_matrices()[0], rtol=0, atol=1e-12 * np.abs(H).max())
    mpc.step(x, u, reference)
    H_tick, _ = mpc.qp_matrices()
    assert np.array_equal(H_tick, H_tick.T)
    np.testing.assert_array_equal(H_tick, H)
