"""Inverse kinematics of the legs with Pinocchio frame Jacobians (damped least squares).

A target is a foot position in the torso frame (relative to the torso origin, the body
CoM). Each leg is solved on its own three joints, with the base at the identity, by damped
least squares on the foot frame's LOCAL_WORLD_ALIGNED Jacobian; a joint at a limit that
the step would push past is dropped from that step (an active set), and the result is
projected on the limits. A target the leg cannot reach gives the closest posture it found
(least-squares), ``reachable = False``, and never NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from harpy_control.linalg3 import solve3
from harpy_control.robot_model import HarpyModel

__all__ = ["IKResult", "LegIK"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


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
    """

    def __init__(
        self,
        robot: HarpyModel,
        tolerance: float = 1e-9,
        damping: float = 1e-3,
        max_iterations: int = 50,
    ) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()
        self.tolerance = tolerance
        self.damping = damping
        self.max_iterations = max_iterations
        self.max_step = 0.05  # [m] of foot motion asked of one linearised step
        self._max_step_scale = 1.0
        self._damp = damping**2 * np.eye(3)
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
        self.lower = [p.lower_limits[np.array(leg.v_index) - 6] for leg in self.legs]
        self.upper = [p.upper_limits[np.array(leg.v_index) - 6] for leg in self.legs]

    def foot_position(self, leg: int, joints: np.ndarray) -> np.ndarray:
        """Forward kinematics: foot position in the torso frame for the leg's joints [m]."""
        q = self.q
        q[list(self.legs[leg].q_index)] = joints
        pin.forwardKinematics(self.model, self.data, q)
        return np.array(
            pin.updateFramePlacement(self.model, self.data, self.robot.foot_ids[leg]).translation
        )

    def solve(self, leg: int, target: np.ndarray, initial: np.ndarray) -> IKResult:
        """Joint angles that put the foot of ``leg`` at ``target`` (torso frame) [m].

        Args:
            leg: 0 (left) or 1 (right).
            target: Foot position in the torso frame [m].
            initial: Starting joint angles (the previous solution, for warm starts).
        """
        model, data, q = self.model, self.data, self.q
        qs, vs = self._q_slices[leg], self._v_slices[leg]
        fid = self.robot.foot_ids[leg]
        lo, hi = self.lower[leg], self.upper[leg]
        joints = np.minimum(np.maximum(np.asarray(initial, dtype=float), lo), hi)
        damp = self._damp
        best_norm, best_joints, best_jac = np.inf, joints, np.zeros((3, 3))
        it = 0
        for it in range(1, self.max_iterations + 1):  # noqa: B007 (reported after the loop)
            q[qs] = joints
            jac = pin.computeFrameJacobian(model, data, q, fid, _LWA)[:3, vs]
            err = target - data.oMf[fid].translation
            norm = math.sqrt(float(err @ err))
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
            step = jac.T.dot(solve3(jac.dot(jac.T) + damp, err * scale))
            blocked = ((joints <= lo) & (step < 0.0)) | ((joints >= hi) & (step > 0.0))
            if blocked.any():  # joints held at a limit: solve with the free joints only
                free = jac * ~blocked
                step = free.T.dot(solve3(free.dot(free.T) + damp, err * scale))
            new = np.minimum(np.maximum(joints + step, lo), hi)
            if float(np.abs(new - joints).max()) < 1e-14:
                break  # stuck on a limit, or at the closest reachable point
            joints = new
        self._max_step_scale = 1.0
        return IKResult(
            joints=best_joints,
            reachable=best_norm < max(self.tolerance, 1e-6),
            error=best_norm,
            iterations=it,
            jacobian=best_jac,
        )
