"""URDF scalings: a link's mass and length multiplied, checked through Pinocchio's model of
the generated URDF (masses, inertias, kinematics), and unknown links refused."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from harpy_control import RobotModel
from harpy_control.exceptions import SweepError
from sim.sweep.urdf_scaling import scale_urdf


@pytest.fixture(scope="module")
def base() -> RobotModel:
    return RobotModel.load()


def test_mass_scaling_multiplies_mass_and_inertia(base) -> None:
    scaled = RobotModel(scale_urdf(base.urdf_text, [("mass", "torso", 1.1)]))
    m0, m1 = base.params.torso_mass, scaled.params.torso_mass
    assert m1 == pytest.approx(1.1 * m0, rel=1e-12)
    assert scaled.params.total_mass == pytest.approx(base.params.total_mass + 0.1 * m0)
    np.testing.assert_allclose(
        scaled.model.inertias[1].inertia, 1.1 * base.model.inertias[1].inertia
    )


def test_length_scaling_stretches_both_thighs(base) -> None:
    s = 1.2
    scaled = RobotModel(scale_urdf(base.urdf_text, [("length", "thigh", s)]))
    for side in ("left", "right"):
        hip = base.model.getJointId(f"{side}_hip_sagittal")
        knee = base.model.getJointId(f"{side}_knee")
        p0 = base.model.jointPlacements[knee].translation
        p1 = scaled.model.jointPlacements[knee].translation
        np.testing.assert_allclose(p1, s * p0, rtol=1e-12)  # the knee, seen from the hip
        i0, i1 = base.model.inertias[hip], scaled.model.inertias[hip]
        assert i1.mass == pytest.approx(i0.mass)
        np.testing.assert_allclose(i1.lever, s * i0.lever, rtol=1e-12)
        np.testing.assert_allclose(i1.inertia, s * s * i0.inertia, rtol=1e-12)
    # the stretched thigh moves the feet: forward kinematics at the neutral posture
    q = pin.neutral(base.model)
    f0 = base.frame_positions(q, base.foot_ids)
    f1 = scaled.frame_positions(q, scaled.foot_ids)
    assert not np.allclose(f0, f1)
    assert scaled.params.legs[0].max_reach > base.params.legs[0].max_reach


def test_unknown_links_and_bad_factors_are_refused(base) -> None:
    with pytest.raises(SweepError, match=r"no link 'tail'.*left_thigh"):
        scale_urdf(base.urdf_text, [("mass", "tail", 1.0)])
    with pytest.raises(SweepError, match="positive factor"):
        scale_urdf(base.urdf_text, [("mass", "torso", -1.0)])
    with pytest.raises(SweepError, match="unknown scaling 'width'"):
        scale_urdf(base.urdf_text, [("width", "torso", 1.0)])
