"""Inverse kinematics of the legs with Pinocchio frame Jacobians (damped least squares).

A target is a foot position in the torso frame (relative to the torso origin, the body
CoM). Each leg is solved on its own three joints, with the base at the identity, by damped
least squares on the foot frame's LOCAL_WORLD_ALIGNED Jacobian; a joint at a limit that
the step would push past is dropped from that step (an active set), and the result is
projected on the limits. A target the leg cannot reach gives the closest posture it found
(least-squares), ``reachable = False``, and never NaN.

The iteration runs compiled where it is built (``kernel/ik/leg_ik.cpp``, the same steps on the
same Pinocchio, held to this module's Python by ``tests/twins/test_ik_kernel.py``) unless
``LegIK(backend="python")`` (``HARPY_IK`` sets the default; :mod:`harpy_control.backend`).
The Python (:meth:`LegIK.solve_python`) is the reference and the fallback.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from harpy_control.backend import CompiledTwin
from harpy_control.exceptions import ScenarioError
from harpy_control.numerics.linalg3 import damped_least_squares3
from harpy_control.robot.model import RobotModel

__all__ = ["IK", "IK_ENV", "IKResult", "LegIK"]

logger = logging.getLogger(__name__)

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

IK_ENV = "HARPY_IK"
"""Environment variable: the default ``backend`` of the IK (:mod:`harpy_control.backend`)."""

IK = CompiledTwin("harpy_control.robot._harpy_ik", IK_ENV, "compiled leg IK")
"""The IK's compiled twin (``kernel/ik/leg_ik.cpp``)."""


@dataclass(frozen=True)
class IKResult:
    """Result of one leg solve.

    Attributes:
        joints: The leg's (hip frontal, hip sagittal, knee) angles [rad].
        reachable: Whether the foot reached the target within ``tolerance``.
        error: Remaining distance from foot to target [m].
        iterations: Gauss-Newton iterations used.
        jacobian: Foot Jacobian w.r.t. the three joints at the solution, torso frame (3, 3).
    """

    joints: np.ndarray
    reachable: bool
    error: float
    iterations: int
    jacobian: np.ndarray


class LegIK:
    """Damped least-squares IK of each leg, on the robot's own Pinocchio model.

    Args:
        robot: The model; leg joints, feet and limits come from it.
        tolerance: Convergence on the foot position [m].
        damping: Levenberg damping of the least-squares step [m]. Steps are also capped
            at 5 cm of foot motion and halved whenever one makes the error grow.
        max_iterations: Iteration cap per solve.
        backend: ``"compiled"``, ``"python"`` or ``"auto"`` (the compiled IK where it
            loads); ``None``: ``$HARPY_IK``, else ``auto``. Where the robot's model is
            not the one its URDF text builds (changed after loading), the compiled IK
            cannot stand for it: ``auto`` then runs the Python with a logged warning.

    Attributes:
        compiled: Whether :meth:`solve` runs the compiled iteration.
    """

    def __init__(
        self,
        robot: RobotModel,
        tolerance: float = 1e-9,
        damping: float = 1e-3,
        max_iterations: int = 50,
        backend: str | None = None,
    ) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()
        self.tolerance = tolerance
        self.damping = damping
        self.max_iterations = max_iterations
        # [m] of foot motion asked of one linearised step: a safeguard of the solver (a
        # shorter leg takes more iterations, lands on the same joints), not a robot length
        self.max_step = 0.05
        self._max_step_scale = 1.0
        self._q_slices: list[slice] = []
        self._v_slices: list[slice] = []
        for leg in robot.params.legs:
            for index, out in ((leg.q_index, self._q_slices), (leg.v_index, self._v_slices)):
                if list(index) != list(range(index[0], index[0] + 3)):
                    raise ValueError(f"{leg.side} leg joints are not consecutive in q/v")
                out.append(slice(index[0], index[0] + 3))
        self.q = robot.neutral()
        self.legs = robot.params.legs
        p = robot.params
        # each leg's joint limits, (lower, upper) per joint, as the iteration's floats
        self._bounds = [
            tuple((float(p.lower_limits[i - 6]), float(p.upper_limits[i - 6])) for i in leg.v_index)
            for leg in self.legs
        ]
        self.kernel = self._compiled(IK.load(backend), backend == "compiled")
        self.compiled = self.kernel is not None

    def _compiled(self, module, required: bool):
        """The compiled IK on the robot's URDF text, if it stands for ``robot.model``: the
        feet and their Jacobians at a probe posture of each leg (its joints' mid-range)
        as Pinocchio gives them on ``robot.model``."""
        if module is None:
            return None
        robot = self.robot
        kernel = module.LegIK(
            robot.urdf_text,
            [robot.model.frames[i].name for i in robot.foot_ids],
            [leg.q_index[0] for leg in self.legs],
            [leg.v_index[0] for leg in self.legs],
            np.array(self._bounds, dtype=float).reshape(len(self.legs), 3, 2),
        )
        same = (kernel.nq, kernel.nv) == (robot.nq, robot.nv)
        for k, bounds in enumerate(self._bounds):
            if not same:
                break
            probe = np.array([0.5 * (lo + hi) for lo, hi in bounds])
            foot, jac = kernel.foot(k, probe)
            q = self.q.copy()
            q[self._q_slices[k]] = probe
            expected = pin.computeFrameJacobian(self.model, self.data, q, robot.foot_ids[k], _LWA)
            same = np.allclose(foot, self.data.oMf[robot.foot_ids[k]].translation, atol=1e-12)
            same = same and np.allclose(jac, expected[:3, self._v_slices[k]], atol=1e-12)
        if same:
            return kernel
        message = "the robot's model is not the one its URDF text builds (changed since?)"
        if required:
            raise ScenarioError(f"{IK_ENV}=compiled: {message}")
        logger.warning("compiled leg IK: %s; the IK runs in Python", message)
        return None

    def foot_position(self, leg: int, joints: np.ndarray) -> np.ndarray:
        """Forward kinematics: foot position in the torso frame for the leg's joints [m]."""
        q = self.q
        q[list(self.legs[leg].q_index)] = joints
        pin.forwardKinematics(self.model, self.data, q)
        return np.array(
            pin.updateFramePlacement(self.model, self.data, self.robot.foot_ids[leg]).translation
        )

    def solve(self, leg: int, target: np.ndarray, initial: np.ndarray) -> IKResult:
        """Joint angles that put the foot of ``leg`` at ``target`` (torso frame) [m]:
        :meth:`solve_python`'s iteration, compiled where :attr:`compiled`.

        Args:
            leg: 0 (left) or 1 (right).
            target: Foot position in the torso frame [m].
            initial: Starting joint angles (the previous solution, for warm starts).

        Raises:
            numpy.linalg.LinAlgError: A damped system was singular (``damping = 0`` at a
                singular posture).
        """
        if self.kernel is None:
            return self.solve_python(leg, target, initial)
        joints, error, it, jac, status, det = self.kernel.solve(
            leg,
            np.ascontiguousarray(target, dtype=float),
            np.ascontiguousarray(initial, dtype=float),
            self.tolerance,
            self.damping,
            self.max_iterations,
            self.max_step,
        )
        if status:
            raise np.linalg.LinAlgError(f"singular 3x3 matrix (determinant {det!r})")
        return IKResult(joints, error < max(self.tolerance, 1e-6), error, it, jac)

    def solve_python(self, leg: int, target: np.ndarray, initial: np.ndarray) -> IKResult:
        """:meth:`solve` in Python: the reference the compiled iteration is held to."""
        model, data, q = self.model, self.data, self.q
        qs, vs = self._q_slices[leg], self._v_slices[leg]
        fid = self.robot.foot_ids[leg]
        bounds = self._bounds[leg]  # ((lower, upper) per joint)
        # the iteration on floats: its vectors have three entries
        joints = [
            min(max(x, lo), hi)
            for x, (lo, hi) in zip(np.asarray(initial, dtype=float).tolist(), bounds, strict=True)
        ]
        tx, ty, tz = np.asarray(target, dtype=float).tolist()
        damping2 = self.damping**2
        best_norm, best_joints, best_jac = math.inf, joints, np.zeros((3, 3))
        it = 0
        for it in range(1, self.max_iterations + 1):  # noqa: B007 (reported after the loop)
            q[qs] = joints
            jac = pin.computeFrameJacobian(model, data, q, fid, _LWA)[:3, vs]
            px, py, pz = data.oMf[fid].translation.tolist()
            ex, ey, ez = tx - px, ty - py, tz - pz
            norm = math.sqrt(ex * ex + ey * ey + ez * ez)
            if norm < best_norm:
                best_norm, best_joints, best_jac = norm, joints, jac
            elif norm > best_norm + 1e-12:
                joints = best_joints  # the step made it worse: back off, shorter steps
                self._max_step_scale *= 0.5
                if self._max_step_scale < 1e-6:
                    break
                continue
            if norm < self.tolerance:
                break
            scale = min(1.0, self.max_step * self._max_step_scale / norm)
            err = (ex * scale, ey * scale, ez * scale)
            rows = jac.tolist()
            step = damped_least_squares3(rows, err, damping2)
            blocked = [
                (x <= lo and s < 0.0) or (x >= hi and s > 0.0)
                for x, s, (lo, hi) in zip(joints, step, bounds, strict=True)
            ]
            if any(blocked):  # joints held at a limit: solve with the free joints only
                free = [
                    [0.0 if b else j for j, b in zip(row, blocked, strict=True)] for row in rows
                ]
                step = damped_least_squares3(free, err, damping2)
            new = [
                min(max(x + s, lo), hi) for x, s, (lo, hi) in zip(joints, step, bounds, strict=True)
            ]
            if max(abs(n - x) for n, x in zip(new, joints, strict=True)) < 1e-14:
                break  # stuck on a limit, or at the closest reachable point
            joints = new
        self._max_step_scale = 1.0
        return IKResult(
            joints=np.array(best_joints),
            reachable=best_norm < max(self.tolerance, 1e-6),
            error=best_norm,
            iterations=it,
            jacobian=best_jac,
        )
