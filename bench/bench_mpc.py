"""Time the flight MPC's tick, its QP through every selectable solver, and the interior-point NLP.

    python -m bench.bench_mpc [--repeats N] [--json out.json] [--solvers proxqp,daqp,...]

All in one run, on the paper's first jump (a = 0.9, b = 0.8, 1.5 s) flown in closed loop
on the nonlinear two-body model (RK4, 0.5 ms; MPC at 100 Hz, horizon 10):

* the MPC tick (linearisation, condensing, the hot start, else ProxQP's update and solve)
  with p50 and p99, the ticks the hot start solved, and its parts, on both ticks: the
  compiled one (``kernel/mpc/mpc_kernel.cpp``, where built; the default) and the Python one
  (``HARPY_MPC=python``, its reference); the same ticks replayed back to back on the
  flight's recorded states (warm caches: the loop's RK4 in between is what makes the first
  figure larger);
* the default tick again with every QP given to ProxQP (``hot_start=False``), and on a box
  tight enough that the flight takes and releases bounds (the hot start misses wherever
  the active set changes);
* the tick inside ``paper`` itself (its flights, every controller on, the step kernel in
  between), from the record's signals;
* the solver table: the QP sequence of one such flight recorded (every tick's ``H``, ``g``
  and warm start) and solved again by each selectable solver (``FlightMPC(solver=...)``:
  ProxQP's dense update, the others through ``qpsolvers``), per solve p50 / p99 and the
  largest difference of the solution from ProxQP's; and each solver flying the jump itself,
  its tick p50 / p99, all on the Python tick (the same glue around every solver) without
  the hot start;
* the nonlinear MPC the paper solved (same cost, the two-body dynamics by RK4 multiple
  shooting, input bounds) by IPOPT through CasADi, warm-started from the previous
  solution, if ``casadi`` is installed (``pip install -e '.[bench]'``);
* the tick against the horizon length (10, 20, 40, 80).

``--solvers`` names the solvers of the table (default: those of ``SOLVERS`` installed here);
an unknown or uninstalled name stops the bench with one line and exit code 2.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from typing import Any

import numpy as np

from bench.report import add_quick, emit, require_ok
from harpy_control import RobotModel
from harpy_control.exceptions import ScenarioError
from harpy_control.flight.mpc import MPC, BallisticReference, FlightMPC
from harpy_control.flight.qp_solvers import available_qp_solvers, make_qp_solver
from harpy_control.flight.two_body_model import TwoBodyModel
from sim.loop.simulator import Simulator
from sim.scenario.loader import load_scenario

KNEE = 0.38  # the jump controller's flight posture
TIGHT = (6.0, 45.0, 3.0)  # a box the flight takes and leaves bounds of (the weight: 40 N)
A, B = 0.9, 0.8
SOLVERS = ("proxqp", "daqp", "quadprog", "osqp", "clarabel")


def take_off(mpc: FlightMPC) -> np.ndarray:
    """The balanced hover at 0.7 m, moving at the jump's speed."""
    x, _ = mpc.hover_state(height=0.7)
    x[4] = A
    return x


def fly(mpc: FlightMPC, ticks: int, on_tick=None) -> dict[str, Any]:
    """Closed loop over ``ticks`` MPC ticks; ``on_tick(k, x, u_prev, ref_fn)`` sees each.
    Returns the tick and solve times, the RMS CoM error, the failures, and each tick's
    state, last input and reference horizon (to replay)."""
    tb = mpc.model
    x = take_off(mpc)
    ref = BallisticReference(tuple(tb.com(x[:4])), A, B)
    u = np.array([0.0, tb.gravity * (tb.m1 + tb.m2), 0.0])
    ticks_us, solves_us, errors, statuses, inputs, hot = [], [], [], [], [], []
    for i in range(ticks):
        t = i * mpc.dt

        def ref_fn(k: int, t: float = t) -> tuple[np.ndarray, np.ndarray]:
            return ref.position(t + k * mpc.dt), ref.velocity(t + k * mpc.dt)

        horizon = ref.horizon(t, mpc.dt, mpc.N)

        if on_tick is not None:
            on_tick(i, x, u, ref_fn)
        inputs.append((x, u, horizon))
        res = mpc.step(x, u, horizon)
        u = res.u
        ticks_us.append(res.tick_us)
        solves_us.append(res.solve_us)
        statuses.append(res.status)
        hot.append(res.hot)
        for _ in range(round(mpc.dt / 5e-4)):
            x = tb.rk4_step(x, u, 5e-4)
        errors.append(float(np.linalg.norm(tb.com(x[:4]) - ref.position(t + mpc.dt))))
    return {
        "tick_us": ticks_us,
        "solve_us": solves_us,
        "rms_m": float(np.sqrt(np.mean(np.square(errors)))),
        "failures": sum(s != "solved" for s in statuses),
        "hot": sum(hot),
        "inputs": inputs,
    }


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q))


def record_qps(tb: TwoBodyModel, ticks: int) -> list[tuple[np.ndarray, ...]]:
    """Every tick's QP of one closed-loop flight with the default solver: ``(H, g, guess,
    ProxQP's solution)``, on the Python tick (the compiled one does not call ``solver``),
    without the hot start (which would solve most of them before the solver)."""
    mpc = FlightMPC(tb, backend="python", hot_start=False)
    solver = mpc.solver
    recorded = []

    class Recording:
        def __getattr__(self, name: str) -> Any:
            return getattr(solver, name)

        def solve(self, H: np.ndarray, g: np.ndarray, guess: np.ndarray) -> Any:
            out = solver.solve(H, g, guess)
            x = None if out.x is None else out.x.copy()
            recorded.append((H.copy(), g.copy(), guess.copy(), x))
            return out

    mpc.solver = Recording()  # type: ignore[assignment]
    fly(mpc, ticks)
    return recorded


def solver_table(
    tb: TwoBodyModel, names: list[str], repeats: int, ticks: int
) -> dict[str, dict[str, Any]]:
    """Each solver on the same recorded QPs (its time per solve, p50 / p99 over every solve
    of every repeat, and its largest difference from ProxQP's solution), and flying the
    jump itself (its tick p50 / p99 and RMS CoM error)."""
    qps = record_qps(tb, ticks)
    probe = FlightMPC(tb, backend="python")
    lower, upper = probe.bounds()
    table: dict[str, dict[str, Any]] = {}
    for name in names:
        times, diff, failed = [], 0.0, 0
        for _ in range(repeats):
            solver = make_qp_solver(name, lower, upper, 200)
            for H, g, guess, reference in qps:
                t0 = time.perf_counter()
                out = solver.solve(H, g, guess)
                times.append((time.perf_counter() - t0) * 1e6)
                if out.x is None or reference is None:
                    failed += 1
                else:
                    diff = max(diff, float(np.abs(out.x - reference).max()))
        ticks_us: list[float] = []
        rms = []
        for _ in range(repeats):
            mpc = FlightMPC(tb, solver=name, backend="python", hot_start=False)
            flown = fly(mpc, ticks)
            ticks_us += flown["tick_us"]
            rms.append(flown["rms_m"])
        table[name] = {
            "solve_us_p50": _pct(times, 50),
            "solve_us_p99": _pct(times, 99),
            "max_diff_from_proxqp": diff,
            "failures": failed,
            "tick_us_p50": _pct(ticks_us, 50),
            "tick_us_p99": _pct(ticks_us, 99),
            "flight_rms_m": statistics.median(rms),
        }
    return table


def tick_figures(
    tb: TwoBodyModel, path: str, repeats: int, flight: int, **options: Any
) -> dict[str, Any]:
    """The tick on ``path`` (``"compiled"`` or ``"python"``; ``options`` to
    :class:`FlightMPC`, e.g. ``hot_start=False``): over ``repeats`` closed-loop flights of
    ``flight`` ticks, p50 / p99 of the tick and of its solve and the ticks the hot start
    solved; the same ticks back to back on the last flight's states; the tick's parts; the
    RMS CoM error and failures."""
    ticks, solves, rms, fails, hot = [], [], [], 0, 0
    for _ in range(repeats):
        out = fly(FlightMPC(tb, backend=path, **options), flight)
        ticks += out["tick_us"]
        solves += out["solve_us"]
        rms.append(out["rms_m"])
        fails += out["failures"]
        hot += out["hot"]
    # the same ticks back to back, on the last flight's states (the same QPs: the MPC's
    # only memory is its plan, which follows the same states the same way)
    replayed: list[float] = []
    parts: list[tuple[float, float, float]] = []
    for _ in range(repeats):
        mpc = FlightMPC(tb, backend=path, **options)
        for x, u, horizon in out["inputs"]:
            replayed.append(mpc.step(x, u, horizon).tick_us)
            if mpc.kernel is not None:
                parts.append(mpc.kernel.parts_us())
    x = take_off(mpc)
    u = np.array([0.0, 40.0, 0.0])
    horizon = out["inputs"][len(out["inputs"]) // 2][2]
    t0 = time.perf_counter()
    for _ in range(200):
        mpc.targets(*horizon)
    targets_us = (time.perf_counter() - t0) / 200 * 1e6
    figures = {
        "tick_us_p50": _pct(ticks, 50),
        "tick_us_p99": _pct(ticks, 99),
        "solve_us_p50": _pct(solves, 50),
        "solve_us_p99": _pct(solves, 99),
        "tick_replayed_us_p50": _pct(replayed, 50),
        "tick_replayed_us_p99": _pct(replayed, 99),
        "flight_rms_m": statistics.median(rms),
        "failures": fails,
        "hot_ticks": hot,
        "ticks": len(ticks),
        "python_targets_us": targets_us,
    }
    if parts:  # measured inside the compiled tick, back to back
        lin, cond, _ = np.median(np.array(parts), axis=0).tolist()
        figures.update(linearise_us=lin, condense_us=cond)
    else:
        t0 = time.perf_counter()
        for _ in range(200):
            mpc._affine_model(x, u)
        figures["linearise_us"] = (time.perf_counter() - t0) / 200 * 1e6
    return figures


def paper_ticks() -> dict[str, Any]:
    """The MPC's ticks inside ``paper`` (every controller, on the step kernel the package
    loads): p50 / p99 of the tick and the ticks the hot start solved, from the record's
    signals (each flight tick's value once)."""
    scenario = load_scenario("paper")
    robot = RobotModel.load()
    controllers = scenario.build_controllers()
    sim = Simulator(robot, controllers, scenario.terrain, scenario.ground, dt=scenario.dt)
    q0, v0 = scenario.initial.state(robot, scenario.ground, controllers)
    record = sim.run(q0, v0, scenario.duration, scenario=scenario.raw)
    require_ok(record, "'paper'")
    flight = record["mode"] == record.mode_names.index("flight")
    tick = record.signals["mpc_tick_us"][flight]
    first = np.r_[True, tick[1:] != tick[:-1]]  # a tick's value is held until the next
    hot = record.signals["mpc_hot"][flight][first]
    return {
        "tick_us_p50": _pct(tick[first], 50),
        "tick_us_p99": _pct(tick[first], 99),
        "hot_ticks": int(hot.sum()),
        "ticks": int(first.sum()),
    }


def _nlp(mpc: FlightMPC) -> tuple[Any, Any] | None:
    """The nonlinear MPC as a CasADi NLP solved by IPOPT, or ``None`` without casadi."""
    try:
        import casadi as ca
    except ImportError:
        return None
    tb, N, dt = mpc.model, mpc.N, mpc.dt
    f, err_f = _nlp_dynamics(ca, tb, mpc.psi0)
    step = _nlp_step(ca, f, dt)

    X = ca.SX.sym("X", 8, N + 1)
    U = ca.SX.sym("U", 3, N)
    x0 = ca.SX.sym("x0", 8)
    up = ca.SX.sym("up", 3)
    R = ca.SX.sym("R", 8, N)  # targets per step
    Pe = ca.DM(mpc._P if mpc._P is not None else np.zeros((8, 8)))
    W = ca.DM(np.diag(mpc.w))
    Wu = ca.DM(np.diag(mpc.w_u))
    cost = 0
    cons = [X[:, 0] - x0]
    prev = up
    for k in range(N):
        cons.append(X[:, k + 1] - step(X[:, k], U[:, k]))
        e = err_f(X[:, k + 1]) - R[:, k]
        cost += e.T @ W @ e
        du = U[:, k] - prev
        cost += du.T @ Wu @ du
        prev = U[:, k]
    cost += e.T @ Pe @ e
    w = ca.veccat(X, U)
    p = ca.veccat(x0, up, R)
    nlp = {"x": w, "f": cost, "g": ca.vertcat(*cons), "p": p}
    opts = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.tol": 1e-8,
        "ipopt.warm_start_init_point": "yes",
        "ipopt.sb": "yes",
    }
    solver = ca.nlpsol("mpc", "ipopt", nlp, opts)
    return solver, (N, ca)


def _nlp_dynamics(ca: Any, tb: TwoBodyModel, psi0: float) -> tuple[Any, Any]:
    """The two-body dynamics and the MPC's tracked error, as CasADi functions.

    Args:
        ca: The ``casadi`` module.
        tb: The two-body model.
        psi0: The MPC's body-angle offset [rad] (``FlightMPC.psi0``).

    Returns:
        ``f(x, u)``, the state's derivative, and ``e(x)``, the error the cost weighs (CoM,
        angles and their rates).
    """

    def rot(a, v):
        return ca.vertcat(ca.cos(a) * v[0] + ca.sin(a) * v[1], -ca.sin(a) * v[0] + ca.cos(a) * v[1])

    def drot(a, v):
        return ca.vertcat(
            -ca.sin(a) * v[0] + ca.cos(a) * v[1], -ca.cos(a) * v[0] - ca.sin(a) * v[1]
        )

    a1, hip, a2 = (ca.DM(v) for v in (tb.a1, tb.hip, tb.a2))
    x = ca.SX.sym("x", 8)
    u = ca.SX.sym("u", 3)
    q, th, dq, dth = x[2], x[3], x[6], x[7]
    eye2 = ca.SX.eye(2)
    j1 = ca.horzcat(eye2, ca.SX.zeros(2, 1), drot(th, a1))
    dleg = drot(th + q, a2)
    j2 = ca.horzcat(eye2, dleg, drot(th, hip) + dleg)
    rot2 = ca.DM([0, 0, 1, 1])
    M = tb.m1 * j1.T @ j1 + tb.m2 * j2.T @ j2 + tb.I2 * rot2 @ rot2.T
    M[3, 3] += tb.I1
    g = ca.DM([0, tb.gravity])
    acc1 = -rot(th, a1) * dth**2
    acc2 = -rot(th, hip) * dth**2 - rot(th + q, a2) * (dth + dq) ** 2
    h = tb.m1 * j1.T @ (acc1 + g) + tb.m2 * j2.T @ (acc2 + g)
    Bu = ca.vertcat(u, 0)
    f = ca.Function("f", [x, u], [ca.vertcat(x[4:], ca.solve(M, Bu - h))])
    com = (tb.m1 * (x[:2] + rot(th, a1)) + tb.m2 * (x[:2] + rot(th, hip) + rot(th + q, a2))) / (
        tb.m1 + tb.m2
    )
    Jc = ca.jacobian(com, x[:4])
    err = ca.vertcat(com, -(q + th + psi0), th, Jc @ x[4:], -(dq + dth), dth)
    err_f = ca.Function("e", [x], [err])
    return f, err_f


def _nlp_step(ca: Any, f: Any, dt: float) -> Any:
    """One MPC step of ``dt`` [s] of the dynamics ``f``, as a CasADi function of the state
    and the input: two RK4 sub-steps of ``dt / 2``."""
    # one 10 ms step: two RK4 sub-steps
    xs, us = ca.SX.sym("xs", 8), ca.SX.sym("us", 3)
    xn = xs
    for _ in range(2):
        k1 = f(xn, us)
        k2 = f(xn + dt / 4 * k1, us)
        k3 = f(xn + dt / 4 * k2, us)
        k4 = f(xn + dt / 2 * k3, us)
        xn = xn + dt / 12 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("step", [xs, us], [xn])


def run(repeats: int = 3, quick: bool = False, solvers: list[str] | None = None) -> dict[str, Any]:
    """Every figure of the bench (see the module docstring).

    Args:
        repeats: Closed-loop flights (and solver passes) per figure.
        quick: Short flights, no ``paper`` run, no IPOPT, a shorter horizon scan.
        solvers: The solvers of the table; ``None``: :func:`default_solvers`.

    Returns:
        The figures, by name (times in microseconds, errors in metres).
    """
    flight = 20 if quick else 150  # MPC ticks of each flight
    tb = TwoBodyModel.from_robot(RobotModel.load(), KNEE)
    # the closed-loop tick runs on the caches the loop's RK4 leaves, and on a shared machine
    # on those other jobs leave: the load says which the figures met
    res: dict[str, Any] = {"horizon": 10, "knee_rad": KNEE, "load_1min": [os.getloadavg()[0]]}
    res.update(_mpc_tick_figures(tb, repeats, flight, quick))
    mpc = FlightMPC(tb)

    # -- the solver table: the same recorded QPs, and each solver flying the jump
    names = default_solvers() if solvers is None else solvers
    res["solvers"] = solver_table(tb, names, repeats, flight)

    # -- the nonlinear MPC by IPOPT
    res.update(_ipopt_figures(tb, mpc, repeats, quick, res["mpc_tick_us_p50"]))

    # -- the tick against the horizon
    res["horizon_scan"] = _horizon_scan(tb, quick)
    res["load_1min"].append(os.getloadavg()[0])
    return res


def _mpc_tick_figures(tb: TwoBodyModel, repeats: int, flight: int, quick: bool) -> dict[str, Any]:
    """The MPC tick's figures on each tick path, its variants, inside ``paper``, and the
    default path's headline figures.

    Args:
        tb: The two-body model.
        repeats: Closed-loop flights per figure.
        flight: MPC ticks of each flight.
        quick: No ``paper`` run.

    Returns:
        ``mpc_compiled_error``, ``mpc_numpy_fields``, ``mpc_paths``, ``mpc_variants``,
        ``mpc_in_paper``, the default path's ``mpc_tick_us_p50`` and the like,
        ``mpc_default_tick``, ``linearise_us``, ``flight_rms_m`` and ``solver_failures``, in
        that order.
    """
    res: dict[str, Any] = {}
    # -- the MPC tick over the flight, p50/p99 over every tick of every repeat, on each tick:
    # as FlightMPC runs by default (with the hot start), with every QP given to ProxQP, and
    # on a box tight enough that bounds are taken and released along the flight
    paths = ["python"] if MPC.error() is not None else ["compiled", "python"]
    res["mpc_compiled_error"] = MPC.error()
    module = MPC.load("auto")
    # the compiled tick reads numpy arrays from their fields, and makes its results with
    # numpy's C API, where built with numpy's headers
    res["mpc_numpy_fields"] = bool(getattr(module, "NUMPY_FAST_PATH", False))
    res["mpc_paths"] = {path: tick_figures(tb, path, repeats, flight) for path in paths}
    res["mpc_variants"] = {
        "no_hot_start": tick_figures(tb, paths[0], repeats, flight, hot_start=False),
        "tight_box": tick_figures(tb, paths[0], repeats, flight, u_max=TIGHT),
    }
    res["mpc_in_paper"] = None if quick else paper_ticks()
    default = res["mpc_paths"][paths[0]]  # what FlightMPC runs by default here
    res.update({f"mpc_{key}": default[key] for key in ("tick_us_p50", "tick_us_p99",
                "solve_us_p50", "solve_us_p99", "tick_replayed_us_p50",
                "tick_replayed_us_p99")})  # fmt: skip
    res.update(
        mpc_default_tick=paths[0],
        linearise_us=res["mpc_paths"]["python"]["linearise_us"],
        flight_rms_m=default["flight_rms_m"],
        solver_failures=default["failures"],
    )
    return res


def _ipopt_figures(
    tb: TwoBodyModel, mpc: FlightMPC, repeats: int, quick: bool, mpc_tick_us_p50: float
) -> dict[str, Any]:
    """The nonlinear MPC by IPOPT, flying the jump: its tick and its first input against
    the QP MPC's.

    Args:
        tb: The two-body model.
        mpc: The default MPC, whose NLP is built (:func:`_nlp`).
        repeats: More than one: a flight of 150 ticks, else of 40.
        quick: No IPOPT.
        mpc_tick_us_p50: The default MPC tick's p50 [us], for the ratio.

    Returns:
        ``ipopt_tick_us_p50`` (``None`` when quick or without casadi) and, where it ran,
        ``ipopt_tick_us_p99``, ``ratio_ipopt_to_mpc_tick`` and
        ``ipopt_vs_qp_first_input_max_diff``, in that order.
    """
    res: dict[str, Any] = {}
    built = None if quick else _nlp(mpc)
    if built is not None:
        solver, (N, ca) = built
        nlp_us, first_input_diff = _ipopt_flight(tb, solver, N, repeats)
        res["ipopt_tick_us_p50"] = _pct(nlp_us, 50)
        res["ipopt_tick_us_p99"] = _pct(nlp_us, 99)
        res["ratio_ipopt_to_mpc_tick"] = res["ipopt_tick_us_p50"] / mpc_tick_us_p50
        res["ipopt_vs_qp_first_input_max_diff"] = first_input_diff
    else:
        res["ipopt_tick_us_p50"] = None
    return res


def _ipopt_flight(tb: TwoBodyModel, solver: Any, N: int, repeats: int) -> tuple[list[float], float]:
    """Fly the jump with the QP MPC, solving the NLP at each tick too (warm-started from
    its previous solution).

    Args:
        tb: The two-body model.
        solver: The NLP's IPOPT solver, from :func:`_nlp`.
        N: The horizon [steps].
        repeats: More than one: a flight of 150 ticks, else of 40.

    Returns:
        Each NLP solve's time [us], and the largest difference of its first input from the
        QP MPC's [N].
    """
    nlp_us: list[float] = []
    first_input_diff = 0.0
    warm = None
    probe = FlightMPC(tb)

    def ipopt_tick(k: int, x: np.ndarray, u: np.ndarray, ref_fn) -> None:
        nonlocal warm, first_input_diff
        rows = [ref_fn(j) for j in range(1, N + 1)]
        targets = probe.targets(*(np.array([r[i] for r in rows]) for i in range(2))).T
        p = np.concatenate((x, u, targets.ravel(order="F")))
        if warm is None:
            warm = np.concatenate((np.tile(x, N + 1), np.tile(u, N)))
        n_x = 8 * (N + 1)
        t0 = time.perf_counter()
        sol = solver(
            x0=warm,
            p=p,
            lbg=0,
            ubg=0,
            lbx=np.concatenate((np.full(n_x, -np.inf), np.tile(-probe.u_max, N))),
            ubx=np.concatenate((np.full(n_x, np.inf), np.tile(probe.u_max, N))),
        )
        nlp_us.append((time.perf_counter() - t0) * 1e6)
        warm = np.array(sol["x"]).ravel()
        qp = probe.step(x, u, ref_fn)
        first_input_diff = max(first_input_diff, float(np.abs(warm[n_x : n_x + 3] - qp.u).max()))

    mpc = FlightMPC(tb)
    fly(mpc, 150 if repeats > 1 else 40, on_tick=ipopt_tick)
    return nlp_us, first_input_diff


def _horizon_scan(tb: TwoBodyModel, quick: bool) -> dict[int, dict[str, float]]:
    """The tick and solve p50 [us] against the horizon length (10, 20, 40, 80; 10 and 20
    when quick), over a short flight each."""
    scan = {}
    for n in (10, 20) if quick else (10, 20, 40, 80):
        mpc = FlightMPC(tb, horizon=n)
        out = fly(mpc, 5 if quick else 40)
        scan[n] = {
            "tick_us_p50": _pct(out["tick_us"], 50),
            "solve_us_p50": _pct(out["solve_us"], 50),
        }
    return scan


def default_solvers() -> list[str]:
    """The solvers of :data:`SOLVERS` installed here (ProxQP always is)."""
    installed = set(available_qp_solvers())
    return [name for name in SOLVERS if name in installed]


def parse(argv: list[str] | None) -> argparse.Namespace:
    """``--repeats``, ``--json``, ``--quick`` (as every bench) and ``--solvers``.

    Raises:
        SystemExit: With code 2 and one line when a solver name is unknown or not installed.
    """
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", default=None, help="also write the figures as JSON")
    parser.add_argument(
        "--solvers",
        default=None,
        help="comma-separated qpsolvers names for the solver table (default: "
        + ", ".join(SOLVERS)
        + ", those installed)",
    )
    add_quick(parser)
    args = parser.parse_args(argv)
    if args.solvers is not None:
        args.solvers = [name.strip() for name in args.solvers.split(",") if name.strip()]
        for name in args.solvers:
            try:
                make_qp_solver(name, -np.ones(3), np.ones(3), 1)
            except ScenarioError as exc:
                print(f"bench_mpc: error: {exc}", file=sys.stderr)
                raise SystemExit(2) from exc
    return args


def _tick_rows(label: str, f: dict[str, Any], solve: bool = False) -> list[tuple[str, str]]:
    """The rows of one :func:`tick_figures` block: the closed-loop tick, the ticks the hot
    start solved, the solve (with ``solve``) and the same ticks back to back."""
    rows = [
        (f"MPC tick p50 / p99, {label}", f"{f['tick_us_p50']:.0f} / {f['tick_us_p99']:.0f} us"),
        ("  ticks the hot start solved (no solver call)", f"{f['hot_ticks']} of {f['ticks']}"),
    ]
    if solve:
        rows.append(("  hot start or ProxQP update+solve p50 / p99",
                     f"{f['solve_us_p50']:.0f} / {f['solve_us_p99']:.0f} us"))  # fmt: skip
    replayed = f"{f['tick_replayed_us_p50']:.0f} / {f['tick_replayed_us_p99']:.0f} us"
    rows.append(("  the same ticks back to back: p50 / p99", replayed))
    return rows


def main(argv: list[str] | None = None) -> None:
    args = parse(argv)
    res = run(args.repeats, args.quick, args.solvers)
    rows = [("load average (1 min), start / end", "{:.1f} / {:.1f}".format(*res["load_1min"]))]
    if res["mpc_compiled_error"] is not None:
        rows.append(("compiled MPC tick", f"not built ({res['mpc_compiled_error']})"))
    else:
        fields = res["mpc_numpy_fields"]
        how = "numpy's fields and C API" if fields else "buffer protocol, nanobind's export"
        rows.append(("compiled MPC tick: its arrays", how))
    names = {"compiled": "compiled tick", "python": "Python tick (HARPY_MPC=python)"}
    for path, f in res["mpc_paths"].items():
        rows += _tick_rows(f"{names[path]} (horizon 10, closed loop)", f, solve=True)
        if path == "compiled":
            rows.append(("  back to back: linearisation / targets, error map, condensing",
                         f"{f['linearise_us']:.1f} / {f['condense_us']:.1f} us"))  # fmt: skip
        else:
            rows.append(("  linearisation (closed form) / targets", f"{f['linearise_us']:.0f} / "
                         f"{f['python_targets_us']:.0f} us"))  # fmt: skip
        rows += [
            ("  flight RMS CoM error (two-body model)", f"{f['flight_rms_m'] * 1e3:.4f} mm"),
            ("  solver failures (iteration budget spent or not solved)", f"{f['failures']}"),
        ]
    default = names[next(iter(res["mpc_paths"]))]
    labels = {
        "no_hot_start": f"{default}, every QP to ProxQP (hot_start=False)",
        "tight_box": f"{default}, box u_max = {TIGHT}: bounds taken and released",
    }
    for key, f in res["mpc_variants"].items():
        rows += _tick_rows(labels[key], f)
    if res["mpc_in_paper"] is not None:
        f = res["mpc_in_paper"]
        rows += [
            ("MPC tick p50 / p99 inside `paper` (its flights, every controller)",
             f"{f['tick_us_p50']:.0f} / {f['tick_us_p99']:.0f} us"),
            ("  ticks the hot start solved", f"{f['hot_ticks']} of {f['ticks']}"),
        ]  # fmt: skip
    rows += [
        ("solver table: same recorded QPs (solve p50 / p99, max diff from ProxQP, fails);", ""),
        ("  each solver flying the jump (tick p50 / p99, RMS)", ""),
    ]
    for name, b in res["solvers"].items():
        rows.append(
            (
                f"  {name}: solve",
                f"{b['solve_us_p50']:.0f} / {b['solve_us_p99']:.0f} us, "
                f"{b['max_diff_from_proxqp']:.1e}, {b['failures']}",
            )
        )
        rows.append(
            (
                f"  {name}: tick",
                f"{b['tick_us_p50']:.0f} / {b['tick_us_p99']:.0f} us, "
                f"{b['flight_rms_m'] * 1e3:.1f} mm",
            )
        )
    if res["ipopt_tick_us_p50"] is not None:
        rows += [
            ("nonlinear MPC, IPOPT (CasADi) p50", f"{res['ipopt_tick_us_p50']:.0f} us"),
            ("nonlinear MPC, IPOPT p99", f"{res['ipopt_tick_us_p99']:.0f} us"),
            ("ratio IPOPT / ProxQP MPC tick", f"{res['ratio_ipopt_to_mpc_tick']:.1f} x"),
            (
                "  IPOPT vs QP, first input, largest diff",
                f"{res['ipopt_vs_qp_first_input_max_diff']:.1e} N",
            ),
        ]
    else:
        rows.append(("nonlinear MPC, IPOPT", "casadi not installed"))
    for n, s in res["horizon_scan"].items():
        rows.append(
            (
                f"horizon {n}: tick p50 / solve p50",
                f"{s['tick_us_p50']:.0f} / {s['solve_us_p50']:.0f} us",
            )
        )
    emit(rows, res, args.json)


if __name__ == "__main__":
    main()
