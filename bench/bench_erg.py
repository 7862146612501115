"""Time one ERG update against a ProxQP solve of the same projection, in one run.

    python -m bench.bench_erg [--repeats N] [--json out.json]

The constraints are Harpy's (eq:erg_constraints), built per foot as the walking controller
builds them while standing with the reference 4 cm ahead (erg_stress): 10 rows on a 3-D
reference. The projection is ``min (x_r - x)^T P (x_r - x)`` subject to ``J x + d >= 0``,
solved by ProxQP's dense solver (set up once, then ``update`` + ``solve`` each tick, as
an MPC would) and, with its interface overhead, through ``qpsolvers``.
"""

from __future__ import annotations

import statistics
from typing import Any

import numpy as np
import proxsuite
import qpsolvers

from bench.report import emit, parse_args, per_call_samples
from harpy_control.erg.governor import ExplicitReferenceGovernor
from harpy_control.erg.grf_constraints import GRFConstraints, double_support_split


def standing_constraints() -> tuple[GRFConstraints, np.ndarray, np.ndarray]:
    """Constraints of a standing robot (2 feet, 40 N), reference 4 cm ahead."""
    body = np.array([0.0, 0.0, 0.70])
    feet = np.array([[0.21, 0.04, 0.0], [-0.10, -0.04, 0.0]])
    measured = np.array([[0.0, 0.0, 20.1], [0.0, 0.0, 20.1]])
    stiffness = np.diag([900.0, 0.0, 2500.0])  # a leg's Cartesian stiffness, x and z
    m_kp = 4.1 * 60.0
    split = double_support_split(body, feet, (measured.sum(axis=0), measured[:, 2]))
    assert split is not None

    def foot_forces(x: np.ndarray) -> np.ndarray:
        out = measured.copy()
        dx = (x - body) * np.array([1.0, 0.0, 1.0])
        for k in range(2):
            out[k] += 0.5 * m_kp * np.array([0.0, 0.0, dx[2]]) + stiffness @ dx
        out[:, 2] = split(out.sum(axis=0))
        return out

    cons = GRFConstraints.from_feet(foot_forces, 0.4, 8.0, np.array([True, True]), around=body)
    return cons, body.copy(), body + np.array([0.04, 0.0, 0.0])


def run(repeats: int = 7, quick: bool = False) -> dict[str, Any]:
    cons, x_w, x_r = standing_constraints()
    J, d = cons.J, cons.d
    erg = ExplicitReferenceGovernor(3, alpha=5.0, dt=0.01)
    P = np.eye(3)
    n_in = J.shape[0]
    qp = proxsuite.proxqp.dense.QP(3, 0, n_in)
    qp.settings.eps_abs = 1e-9
    # (WARM_START_WITH_PREVIOUS_RESULT crashed proxsuite 0.8.0 here: its default warm start is used)
    # ProxQP may keep views of the arrays it is given: keep them alive with the solver
    g, lower, upper = -P @ x_r, -d, np.full(n_in, 1e20)
    qp.init(P, g, None, None, J, lower, upper)

    def proxqp_solve() -> None:
        qp.update(g=g)
        qp.solve()

    def qpsolvers_solve() -> None:
        qpsolvers.solve_qp(P, -P @ x_r, G=-J, h=d, solver="proxqp", eps_abs=1e-9)

    calls = 20 if quick else 2000
    erg_us = per_call_samples(lambda: erg.update(x_w, x_r, J, d), calls, repeats)
    qp_us = per_call_samples(proxqp_solve, calls, repeats)
    qps_us = per_call_samples(qpsolvers_solve, calls // 4, repeats)
    x_star = qp.results.x
    return {
        "rows": int(n_in),
        "erg_update_us": statistics.median(erg_us),
        "proxqp_dense_us": statistics.median(qp_us),
        "proxqp_via_qpsolvers_us": statistics.median(qps_us),
        "ratio_proxqp_to_erg": statistics.median(qp_us) / statistics.median(erg_us),
        "ratio_qpsolvers_to_erg": statistics.median(qps_us) / statistics.median(erg_us),
        "projection_feasible": bool((J @ x_star + d).min() > -1e-7),
    }


def main(argv: list[str] | None = None) -> None:
    args = parse_args(__doc__, argv, repeats=7)
    res = run(args.repeats, args.quick)
    print(f"constraints: {res['rows']} rows on a 3-D reference (Harpy standing, 2 feet)")
    rows = [
        ("one ERG update", f"{res['erg_update_us']:.1f} us"),
        ("ProxQP projection, dense, set up once", f"{res['proxqp_dense_us']:.1f} us"),
        ("ProxQP projection through qpsolvers", f"{res['proxqp_via_qpsolvers_us']:.1f} us"),
        ("ratio ProxQP / ERG", f"{res['ratio_proxqp_to_erg']:.2f} x"),
        ("ratio qpsolvers / ERG", f"{res['ratio_qpsolvers_to_erg']:.2f} x"),
    ]
    emit(rows, res, args.json)


if __name__ == "__main__":
    main()
