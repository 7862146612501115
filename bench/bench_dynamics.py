"""Time one dynamics evaluation (and its parts) and the real-time factor of ``stand``.

    python -m bench.bench_dynamics [--repeats N] [--json out.json]

One evaluation is what RK4 calls four times per step, :meth:`Dynamics.evaluate` (the
Python reference): forward kinematics, foot positions and velocities, terrain query and
ground forces, the thruster and ground forces as joint wrenches, ABA; its parts are
:meth:`Dynamics.contacts` and :meth:`Dynamics.acceleration`. One RK4 step is timed on the
Python reference (:func:`sim.physics.integrator.rk4_step`) and on the compiled step kernel, where
it is built: one bounded step called from Python (the call's cost included), and one step
of the loop as the simulation takes it (``advance``: many steps in one call, each with the
servo law, the first stage, the logged row and the checks). Figures are medians over
repeats.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from bench.report import emit, parse_args, per_call_us, require_ok
from harpy_control import RobotModel
from harpy_control.control.contract import JointTargets, Observation
from harpy_control.control.standing import StandingController
from sim.loop.simulator import Simulator, _servo_terms
from sim.physics.dynamics import Dynamics
from sim.physics.ground import GroundModel
from sim.physics.integrator import rk4_step
from sim.physics.kernels import STEP_KERNEL
from sim.physics.step_kernel import StepChecks, StepLog
from sim.scenario.loader import load_scenario


def _loop_step_us(kernel, robot: RobotModel, scenario, steps: int, repeats: int) -> float:
    """One kernel step as the simulation loop takes it: ``advance`` over ``steps`` steps in
    one call (the servo's law, the first stage, the row written to the log, the bounded
    RK4 step, the checks), standing on both feet under the stand posture's PD from ``stand``'s
    initial state; the median over repeats of the wall time per step."""
    q0, v0 = scenario.initial.state(robot, scenario.ground)
    q0[2] -= scenario.initial.drop_height  # on the ground
    stand = StandingController()
    nf = len(robot.foot_ids)
    feet = np.zeros((nf, 3))
    stand.reset(robot, Observation(0.0, q0, v0, feet, feet, feet, np.ones(nf, dtype=bool)))
    n = robot.nv - 6
    hold = JointTargets(stand.q_ref, np.zeros(n), stand.kp_vec, stand.kd_vec)
    servo = _servo_terms(stand.tau_ff, [(hold, 0.0)], 0.0)  # the loop's own servo law
    log = StepLog(steps, robot.nq, robot.nv, len(robot.foot_ids), 0)
    times = []
    for _ in range(max(1, repeats)):
        kernel.reset(q0, v0)
        kernel.servo(*servo, 0.0)
        t0 = time.perf_counter()
        done, stopped = kernel.advance(0, steps, log)
        times.append((time.perf_counter() - t0) / max(done, 1) * 1e6)
        if stopped:
            raise RuntimeError(f"bench_dynamics: the standing robot stopped at step {done}")
    return statistics.median(times)


def run(repeats: int = 5, quick: bool = False) -> dict[str, Any]:
    scenario = load_scenario("stand")
    robot = RobotModel.load()
    q, v = scenario.initial.state(robot, scenario.ground)
    q[2] -= scenario.initial.drop_height  # feet in contact: the ground model does real work
    v = np.random.default_rng(0).normal(scale=0.05, size=robot.nv)
    z = np.zeros(4)  # the bristles, flat as the loop keeps them
    dyn = Dynamics(robot, scenario.terrain, GroundModel(scenario.ground))
    tau = np.zeros(robot.nv - 6)
    thrust = np.zeros((2, 3))
    cs = dyn.contacts(q, v, z)

    tau_full = np.zeros(robot.nv)
    dyn.hold(thrust)

    def rhs(qs, vs, zs):
        return dyn.evaluate(qs, vs, zs, tau_full)

    def two_calls(qs, vs, zs):
        c = dyn.contacts(qs, vs, zs)
        return dyn.acceleration(qs, vs, tau, thrust, c.force), c.bristle_rate

    calls = 40 if quick else 5000
    out: dict[str, Any] = {
        "contacts_us": per_call_us(lambda: dyn.contacts(q, v, z), calls, repeats),
        "acceleration_us": per_call_us(
            lambda: dyn.acceleration(q, v, tau, thrust, cs.force), calls, repeats
        ),
        "dynamics_eval_us": per_call_us(lambda: rhs(q, v, z), calls, repeats),
        "two_call_eval_us": per_call_us(lambda: two_calls(q, v, z), calls, repeats),
        "rk4_step_us": per_call_us(
            lambda: rk4_step(robot.model, rhs, q, v, z, scenario.dt), calls // 4, repeats
        ),
    }
    if STEP_KERNEL.error() is None:
        from sim.physics.compiled_kernel import CompiledStepKernel

        kernel = CompiledStepKernel(
            robot, scenario.terrain, GroundModel(scenario.ground), scenario.dt,
            robot.params.effort_limits, StepChecks(200.0, 0.25, 0.6),
        )  # fmt: skip
        kernel.hold(thrust)
        out["kernel_rk4_step_us"] = per_call_us(
            lambda: kernel.step(q, v, z, tau, scenario.dt), calls, repeats
        )
        out["kernel_eval_us"] = per_call_us(lambda: kernel.evaluate(q, v, z, tau), calls, repeats)
        out["kernel_loop_step_us"] = _loop_step_us(kernel, robot, scenario, calls, repeats)
    rtfs, walls = [], []
    duration = 0.05 if quick else 2.0
    for _ in range(max(1, repeats // 2)):
        sim = Simulator(
            robot, scenario.build_controllers(), scenario.terrain, scenario.ground, scenario.dt
        )
        q0, v0 = scenario.initial.state(robot, scenario.ground)
        record = sim.run(q0, v0, duration, scenario=scenario.raw)
        require_ok(record, "'stand'")
        rtfs.append(record.meta["rtf"])
        walls.append(record.meta["wall_s"])
    out["stand_rtf"] = statistics.median(rtfs)
    out["stand_wall_s"] = statistics.median(walls)
    out["stand_sim_s"] = duration
    out["loop_step_us"] = statistics.median(walls) / (duration / scenario.dt) * 1e6
    return out


def main(argv: list[str] | None = None) -> None:
    args = parse_args(__doc__, argv, repeats=5)
    res = run(args.repeats, args.quick)
    rows = [
        ("one dynamics evaluation (Python reference)", f"{res['dynamics_eval_us']:.2f} us"),
        ("  the same in two calls", f"{res['two_call_eval_us']:.2f} us"),
        ("    kinematics + ground forces", f"{res['contacts_us']:.2f} us"),
        ("    joint wrenches + ABA", f"{res['acceleration_us']:.2f} us"),
        ("one RK4 step (4 evaluations), Python reference", f"{res['rk4_step_us']:.2f} us"),
        ("one loop step of `stand` (all in)", f"{res['loop_step_us']:.2f} us"),
        ("`stand` real-time factor", f"{res['stand_rtf']:.2f} x"),
    ]
    if "kernel_rk4_step_us" in res:
        rows += [
            ("one evaluation, compiled kernel (from Python)", f"{res['kernel_eval_us']:.2f} us"),
            ("one RK4 step, compiled kernel (from Python)", f"{res['kernel_rk4_step_us']:.2f} us"),
            ("one step of the loop, compiled kernel (advance)",
             f"{res['kernel_loop_step_us']:.2f} us"),
        ]  # fmt: skip
    emit(rows, res, args.json)


if __name__ == "__main__":
    main()
