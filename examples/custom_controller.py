"""A user-written frontal stabiliser: PD on the tilt of the torso's z axis (no Euler angles).

harpy run walk --controller walking --controller examples/custom_controller.py:TiltStabilizer
"""

import numpy as np
import pinocchio as pin

from harpy_control.control.contract import Command, Controller


class TiltStabilizer(Controller):
    name = "tilt_stabilizer"
    rate_hz = 100.0

    def __init__(self, kp=150.0, kd=4.0, kp_yaw=20.0, kd_yaw=1.0):
        self.kp, self.kd, self.kp_yaw, self.kd_yaw = kp, kd, kp_yaw, kd_yaw

    def reset(self, robot, observation):
        offsets = robot.params.thruster_offsets  # thruster lever arms, from the URDF
        self.lever = float(offsets[0, 1] - offsets[1, 1])

    def step(self, obs):
        q = obs.q
        rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        omega = rot @ obs.v[3:6]  # world angular velocity
        tilt_x = rot[2, 1]  # ~ roll: z component of the torso's y axis
        heading = np.arctan2(rot[1, 0], rot[0, 0])
        m_roll = -(self.kp * tilt_x + self.kd * omega[0])
        m_yaw = -(self.kp_yaw * heading + self.kd_yaw * omega[2])
        left = np.array([-m_yaw, 0.0, m_roll]) / self.lever  # moments -> force pair
        return Command(thrust=np.stack((left, -left)), signals={"tilt_x": tilt_x})
