"""Time the flight MPC's tick, its QP through other solvers, and the interior-point NLP.

    python -m bench.bench_mpc [--repeats N] [--json out.json]

All in one run, on the paper's first jump (a = 0.9, b = 0.8, 1.5 s) flown in closed loop
on the nonlinear two-body model (RK4, 0.5 ms; MPC at 100 Hz, horizon 10):

* the MPC tick (linearisation, condensing, ProxQP update and solve) with p50 and p99, and
  its parts;
* the same QPs, captured along the flight, through ``qpsolvers`` with every installed
  backend among ProxQP, quadprog, DAQP and Clarabel (median per solve, and the largest
  difference from ProxQP's answer);
* the nonlinear MPC the paper solved (same cost, the two-body dynamics by RK4 multiple
  shooting, input bounds) by IPOPT through CasADi, warm-started from the previous
  solution, if ``casadi`` is installed (``pip install -e '.[bench]'``);
* the tick against the horizon length (10, 20, 40, 80).
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np
import qpsolvers

from bench.report import emit, parse_args
from harpy_control import HarpyModel
from harpy_control.flight_mpc import BallisticReference, FlightMPC
from harpy_control.two_body_model import TwoBodyModel

KNEE = 0.38  # the jump controller's flight posture
A, B = 0.9, 0.8
BACKENDS = ("proxqp", "quadprog", "daqp", "clarabel")


def take_off(mpc: FlightMPC) -> np.ndarray:
    """The balanced hover at 0.7 m, moving at the jump's speed."""
    x, _ = mpc.hover_state(height=0.7)
    x[4] = A
    return x


def fly(mpc: FlightMPC, ticks: int, on_tick=None) -> dict[str, Any]:
    """Closed loop over ``ticks`` MPC ticks; ``on_tick(k, x, u_prev, ref_fn)`` sees each."""
    tb = mpc.model
    x = take_off(mpc)
    ref = BallisticReference(tuple(tb.com(x[:4])), A, B)
    u = np.array([0.0, tb.gravity * (tb.m1 + tb.m2), 0.0])
    ticks_us, solves_us, errors, statuses = [], [], [], []
    for i in range(ticks):
        t = i * mpc.dt

        def ref_fn(k: int, t: float = t) -> tuple[np.ndarray, np.ndarray]:
            return ref.position(t + k * mpc.dt), ref.velocity(t + k * mpc.dt)

        horizon = ref.horizon(t, mpc.dt, mpc.N)

        if on_tick is not None:
            on_tick(i, x, u, ref_fn)
        res = mpc.step(x, u, horizon)
        u = res.u
        ticks_us.append(res.tick_us)
        solves_us.append(res.solve_us)
        statuses.append(res.status)
        for _ in range(round(mpc.dt / 5e-4)):
            x = tb.rk4_step(x, u, 5e-4)
        errors.append(float(np.linalg.norm(tb.com(x[:4]) - ref.position(t + mpc.dt))))
    return {
        "tick_us": ticks_us,
        "solve_us": solves_us,
        "rms_m": float(np.sqrt(np.mean(np.square(errors)))),
        "failures": sum(s != "solved" for s in statuses),
    }


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q))


def _nlp(mpc: FlightMPC) -> tuple[Any, Any] | None:
    """The nonlinear MPC as a CasADi NLP solved by IPOPT, or ``None`` without casadi."""
    try:
        import casadi as ca
    except ImportError:
        return None
    tb, N, dt = mpc.model, mpc.N, mpc.dt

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
    err = ca.vertcat(com, -(q + th + mpc.psi0), th, Jc @ x[4:], -(dq + dth), dth)
    err_f = ca.Function("e", [x], [err])
    # one 10 ms step: two RK4 sub-steps
    xs, us = ca.SX.sym("xs", 8), ca.SX.sym("us", 3)
    xn = xs
    for _ in range(2):
        k1 = f(xn, us)
        k2 = f(xn + dt / 4 * k1, us)
        k3 = f(xn + dt / 4 * k2, us)
        k4 = f(xn + dt / 2 * k3, us)
        xn = xn + dt / 12 * (k1 + 2 * k2 + 2 * k3 + k4)
    step = ca.Function("step", [xs, us], [xn])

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


def run(repeats: int = 3, quick: bool = False) -> dict[str, Any]:
    flight = 20 if quick else 150  # MPC ticks of each flight
    tb = TwoBodyModel.from_robot(HarpyModel.load(), KNEE)
    res: dict[str, Any] = {"horizon": 10, "knee_rad": KNEE}

    # -- the MPC tick over the flight, p50/p99 over every tick of every repeat
    ticks, solves, rms, fails = [], [], [], 0
    captured: list[tuple[np.ndarray, ...]] = []
    for _ in range(repeats):
        mpc = FlightMPC(tb)
        out = fly(mpc, flight)
        ticks += out["tick_us"]
        solves += out["solve_us"]
        rms.append(out["rms_m"])
        fails += out["failures"]
    x = take_off(mpc)
    u = np.array([0.0, 40.0, 0.0])
    t0 = time.perf_counter()
    for _ in range(200):
        mpc._linearise(x, u)
    lin_us = (time.perf_counter() - t0) / 200 * 1e6
    res.update(
        mpc_tick_us_p50=_pct(ticks, 50),
        mpc_tick_us_p99=_pct(ticks, 99),
        mpc_solve_us_p50=_pct(solves, 50),
        mpc_solve_us_p99=_pct(solves, 99),
        linearise_us=lin_us,
        flight_rms_m=statistics.median(rms),
        solver_failures=fails,
    )

    # -- the same QPs through qpsolvers
    mpc = FlightMPC(tb)

    def capture(k: int, x: np.ndarray, u: np.ndarray, ref_fn) -> None:
        if k % 15 == 5 and k > 0:
            probe = FlightMPC(tb)  # the same terminal cost as mpc's: same model and weights
            probe.step(x, u, ref_fn)
            H, g = probe.qp_matrices()
            captured.append((H.copy(), g.copy(), *probe.bounds(), probe.plan.ravel().copy()))

    fly(mpc, flight, on_tick=capture)
    backends: dict[str, Any] = {}
    for name in BACKENDS:
        if name not in qpsolvers.available_solvers:
            continue
        times, diff = [], 0.0
        for H, g, lb, ub, ref_sol in captured:
            samples = []
            for _ in range(repeats * 5):
                t0 = time.perf_counter()
                opts = {"eps_abs": 1e-12} if name == "proxqp" else {}
                sol = qpsolvers.solve_qp(H, g, lb=lb, ub=ub, solver=name, **opts)
                samples.append((time.perf_counter() - t0) * 1e6)
            times.append(statistics.median(samples))
            diff = max(diff, float(np.abs(sol - ref_sol).max()))
        backends[name] = {"solve_us": statistics.median(times), "max_diff_from_proxqp": diff}
    res["qpsolvers"] = backends

    # -- the nonlinear MPC by IPOPT
    built = None if quick else _nlp(mpc)
    if built is not None:
        solver, (N, ca) = built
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
            first_input_diff = max(
                first_input_diff, float(np.abs(warm[n_x : n_x + 3] - qp.u).max())
            )

        mpc = FlightMPC(tb)
        fly(mpc, 150 if repeats > 1 else 40, on_tick=ipopt_tick)
        res["ipopt_tick_us_p50"] = _pct(nlp_us, 50)
        res["ipopt_tick_us_p99"] = _pct(nlp_us, 99)
        res["ratio_ipopt_to_mpc_tick"] = res["ipopt_tick_us_p50"] / res["mpc_tick_us_p50"]
        res["ipopt_vs_qp_first_input_max_diff"] = first_input_diff
    else:
        res["ipopt_tick_us_p50"] = None

    # -- the tick against the horizon
    scan = {}
    for n in (10, 20) if quick else (10, 20, 40, 80):
        mpc = FlightMPC(tb, horizon=n)
        out = fly(mpc, 5 if quick else 40)
        scan[n] = {
            "tick_us_p50": _pct(out["tick_us"], 50),
            "solve_us_p50": _pct(out["solve_us"], 50),
        }
    res["horizon_scan"] = scan
    return res


def main(argv: list[str] | None = None) -> None:
    args = parse_args(__doc__, argv, repeats=3)
    res = run(args.repeats, args.quick)
    rows = [
        ("MPC tick p50 (horizon 10)", f"{res['mpc_tick_us_p50']:.0f} us"),
        ("MPC tick p99", f"{res['mpc_tick_us_p99']:.0f} us"),
        ("  ProxQP update+solve p50", f"{res['mpc_solve_us_p50']:.0f} us"),
        ("  ProxQP update+solve p99", f"{res['mpc_solve_us_p99']:.0f} us"),
        ("  linearisation (finite differences)", f"{res['linearise_us']:.0f} us"),
        ("flight RMS CoM error (two-body model)", f"{res['flight_rms_m'] * 1e3:.1f} mm"),
        ("solver failures (iteration budget spent or not solved)", f"{res['solver_failures']}"),
    ]
    for name, b in res["qpsolvers"].items():
        rows.append((f"same QP via qpsolvers: {name}", f"{b['solve_us']:.0f} us"))
        rows.append(("  largest difference from ProxQP", f"{b['max_diff_from_proxqp']:.1e}"))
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
