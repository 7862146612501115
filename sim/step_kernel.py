"""The step kernel: the simulation's steps between two events of the loop.

Between two controller ticks (or a push starting, a fault's onset, an observed step) the
inputs are held: the thrust, the pushes and the joint servo's law. A kernel takes the steps
of such a stretch on its own. Each step ``i`` (at ``t = i dt``):

1. the servo's torques on the state at the step's start (:meth:`StepKernel.servo`), limited
   to the joints' efforts;
2. the dynamics' first evaluation; a foot that meets a new surface has its bristles start
   undeflected (then the evaluation is repeated);
3. the row ``i`` of the run's log (:class:`StepLog`);
4. one bounded RK4 step (:func:`sim.stiff_step.bounded_step`);
5. a check of the new state: a large or non-finite rate, a low torso or a large tilt hand
   the step back to the loop, which decides (a fall, a divergence, or go on).

Two kernels do this: :class:`PythonStepKernel`, written for reading on
:class:`sim.dynamics.Dynamics` (the oracle), and the compiled one (``sim/_kernel``, C++ on
Pinocchio), held equal to it by ``tests/test_step_kernel.py``. :func:`kernel_class` picks
the compiled one where it is built and loads, unless ``HARPY_KERNEL=python``.
"""

from __future__ import annotations

import logging
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from harpy_control.exceptions import ScenarioError
from harpy_control.robot_model import HarpyModel
from sim.disturbances import Push
from sim.dynamics import ContactState, Dynamics
from sim.ground import GroundModel
from sim.stiff_step import bounded_step
from sim.terrain import NO_CONTACT, Terrain

__all__ = [
    "KERNEL_ENV",
    "StepChecks",
    "StepLog",
    "PythonStepKernel",
    "compiled_kernel_error",
    "ModelMismatch",
    "kernel_class",
    "kernel_notice",
    "make_kernel",
]

logger = logging.getLogger(__name__)

KERNEL_ENV = "HARPY_KERNEL"
"""Environment variable: ``python`` forces the Python kernel, ``compiled`` requires the
compiled one; unset (or ``auto``): the compiled one where it loads."""


@dataclass(frozen=True)
class StepChecks:
    """What hands a step back to the loop (the loop's :class:`SimulationLimits`).

    Attributes:
        max_speed: Largest |v| entry [m/s, rad/s].
        fall_height: Torso heights below this are checked [m].
        tilt_quick: Base quaternions with ``|q_x| + |q_y|`` above this are checked.
    """

    max_speed: float
    fall_height: float
    tilt_quick: float


class StepLog:
    """The per-step rows of a run, filled by a kernel (preallocated for ``n`` steps).

    Attributes:
        q, v: State at each step's start.
        tau: Joint torques asked for (before the effort limits).
        grf, foot_pos, foot_surface: The feet at each step's start (world frame).
        bristle: Bristle deflections at each step's start, ``(n, 2 n_feet)``.
        push_point: World point of each push, ``(n, n_pushes, 3)``.
    """

    def __init__(self, n: int, nq: int, nv: int, n_feet: int, n_pushes: int) -> None:
        self.q = np.zeros((n, nq))
        self.v = np.zeros((n, nv))
        self.tau = np.zeros((n, nv - 6))
        self.grf = np.zeros((n, n_feet, 3))
        self.foot_pos = np.zeros((n, n_feet, 3))
        self.foot_surface = np.zeros((n, n_feet), dtype=np.int64)
        self.bristle = np.zeros((n, 2 * n_feet))
        self.push_point = np.zeros((n, n_pushes, 3))


class PythonStepKernel:
    """The step kernel in Python, on :class:`~sim.dynamics.Dynamics` (the reference).

    Args:
        robot: The model.
        terrain: Ground and obstacles.
        ground: The ground law.
        dt: The step [s].
        effort: Joint effort limits [N m].
        checks: When a step is handed back.
        pushes: Every push of the run (their points are logged each step).
    """

    name = "python"

    def __init__(
        self,
        robot: HarpyModel,
        terrain: Terrain,
        ground: GroundModel,
        dt: float,
        effort: np.ndarray,
        checks: StepChecks,
        pushes: Sequence[Push] = (),
    ) -> None:
        self.dynamics = Dynamics(robot, terrain, ground)
        self.model = robot.model
        self.dt = float(dt)
        self.effort = np.asarray(effort, dtype=float)
        self.checks = checks
        self.pushes = tuple(pushes)
        nj = robot.nv - 6
        self.q = pin.neutral(robot.model)
        self.v = np.zeros(robot.nv)
        self.z = np.zeros(2 * self.dynamics.n_feet)
        self._surface = [NO_CONTACT] * self.dynamics.n_feet
        self._servo = (np.zeros(nj), np.zeros(nj), np.zeros(nj), np.zeros(nj), 0.0)
        self._tau = np.zeros(robot.nv)  # the evaluation's generalized forces; [6:] torques

    # ------------------------------------------------------------------ held inputs
    def reset(self, q: np.ndarray, v: np.ndarray) -> None:
        """Start from ``(q, v)`` with undeflected bristles."""
        self.q = np.array(q, dtype=float)
        self.v = np.array(v, dtype=float)
        self.z = np.zeros_like(self.z)
        self._surface = [NO_CONTACT] * len(self._surface)

    def hold(self, thrust: np.ndarray) -> None:
        """Hold the thrusters' world forces ``(n_thrusters, 3)`` [N]."""
        self.dynamics.hold(thrust)

    def push(self, pushes: Sequence[Push]) -> None:
        """Hold the pushes acting now (a subset of the run's)."""
        self.dynamics.push(pushes)

    def servo(
        self, c0: np.ndarray, c1: np.ndarray, kp: np.ndarray, kd: np.ndarray, t_tick: float
    ) -> None:
        """Hold the joint law ``tau(t) = c0 + (t - t_tick) c1 - kp q_j - kd v_j`` (the held
        torques and the servo's PD, regrouped by the loop), limited to the efforts."""
        f = np.array
        self._servo = (f(c0, float), f(c1, float), f(kp, float), f(kd, float), float(t_tick))

    # ------------------------------------------------------------------ the steps
    def observe(self) -> ContactState:
        """The feet at the current state, as the next step starts (new surfaces' bristles
        undeflected)."""
        self._first_stage()
        return self.dynamics.last_contacts()

    def advance(self, i0: int, i1: int, log: StepLog) -> tuple[int, bool]:
        """Steps ``i0 .. i1 - 1``, their rows written to ``log``.

        Returns:
            ``(i, checked)``: the steps taken so far (``i1``, or the step after one the
            checks handed back) and whether the checks did.
        """
        model, dt, dyn = self.model, self.dt, self.dynamics
        checks = self.checks
        max_speed2 = checks.max_speed**2
        tau = self._tau

        def rhs(qs: np.ndarray, vs: np.ndarray, zs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return dyn.evaluate(qs, vs, zs, tau)

        for i in range(i0, i1):
            asked = self._joint_torques(i * dt)
            first = self._first_stage()
            cs = dyn.last_contacts()
            log.q[i], log.v[i], log.tau[i], log.bristle[i] = self.q, self.v, asked, self.z
            log.grf[i], log.foot_pos[i], log.foot_surface[i] = cs.force, cs.position, cs.surface
            for k, p in enumerate(self.pushes):
                log.push_point[i, k] = p.world_point(dyn.data)
            q, v, z, _ = bounded_step(model, rhs, self.q, self.v, self.z, dt, first)
            self.q, self.v, self.z = q, v, z
            if not (v.dot(v) <= max_speed2 and math.isfinite(z.dot(z))) or (
                q[2] < checks.fall_height or abs(q[3]) + abs(q[4]) > checks.tilt_quick
            ):
                return i + 1, True
        return i1, False

    def _joint_torques(self, t: float) -> np.ndarray:
        """The servo's law at the current state, before the limits (the limited ones go into
        the evaluation's generalized forces)."""
        c0, c1, kp, kd, t_tick = self._servo
        asked = c0 + (t - t_tick) * c1 - kp * self.q[7:] - kd * self.v[6:]
        self._tau[6:] = np.minimum(np.maximum(asked, -self.effort), self.effort)
        return asked

    def _first_stage(self) -> tuple[np.ndarray, np.ndarray]:
        """The step's first evaluation; a foot on a new surface starts with its bristles
        undeflected."""
        dyn = self.dynamics
        first = dyn.evaluate(self.q, self.v, self.z, self._tau)
        now = dyn.last_contacts().surface.tolist()
        moved = [k for k, s in enumerate(now) if s >= 0 and s != self._surface[k]]
        if moved:
            self.z = self.z.copy()
            for k in moved:
                self.z[2 * k : 2 * k + 2] = 0.0
            first = dyn.evaluate(self.q, self.v, self.z, self._tau)
        self._surface = now
        return first


_compiled_error: str | None = None
_notice_given = False


class ModelMismatch(ValueError):
    """The compiled kernel cannot stand for this robot: it builds its model from the robot's
    URDF text, and the robot's model was changed after loading (but for its gravity)."""


def make_kernel(kernel_type: type, robot: HarpyModel, *args: Any) -> Any:
    """``kernel_type(robot, *args)``; where the compiled kernel refuses the robot's model
    (:class:`ModelMismatch`), the Python kernel on that model instead, with a logged
    warning."""
    try:
        return kernel_type(robot, *args)
    except ModelMismatch as exc:
        logger.warning("%s: this run takes the Python step kernel", exc)
        return PythonStepKernel(robot, *args)


def compiled_kernel_error() -> str | None:
    """Why the compiled kernel does not load here (``None``: it does)."""
    _load_compiled()
    return _compiled_error


def _load_compiled() -> type | None:
    global _compiled_error
    try:
        from sim._kernel_py import CompiledStepKernel
    except ImportError as exc:  # not built, or built against another Pinocchio
        _compiled_error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return None
    _compiled_error = None
    return CompiledStepKernel


def kernel_class(choice: str | None = None) -> type:
    """The step kernel to use: ``choice`` (or ``$HARPY_KERNEL``) ``python``, ``compiled``
    or ``auto``; ``auto`` takes the compiled kernel where it loads, else says once, in one
    line, that it runs on the Python path (:func:`kernel_notice`)."""
    choice = (os.environ.get(KERNEL_ENV, "auto") if choice is None else choice).strip().lower()
    if choice == "python":
        return PythonStepKernel
    if choice not in ("", "auto", "compiled"):
        raise ScenarioError(f"{KERNEL_ENV} = {choice!r}: expected 'python', 'compiled' or 'auto'")
    compiled = _load_compiled()
    if compiled is not None:
        return compiled
    if choice == "compiled":
        raise ScenarioError(
            f"{KERNEL_ENV}=compiled, but the compiled kernel does not load: {_compiled_error}"
        )
    notice = kernel_notice()
    if notice is not None:
        print(notice, file=sys.stderr)
    return PythonStepKernel


def kernel_notice() -> str | None:
    """The one line that says runs take the Python path because the compiled kernel does
    not load (``HARPY_KERNEL`` unset or ``auto``), the first time it is asked for in this
    process; ``None`` after that, or where the kernel loads or another choice is made.
    :func:`kernel_class` prints it on stderr; the CLI takes it first and prints it with its
    run's output on stdout, so that its errors stay one line on stderr."""
    global _notice_given
    choice = os.environ.get(KERNEL_ENV, "auto").strip().lower()
    if _notice_given or choice not in ("", "auto") or _load_compiled() is not None:
        return None
    _notice_given = True
    return f"harpy: compiled step kernel unavailable ({_compiled_error}); using the Python path"
