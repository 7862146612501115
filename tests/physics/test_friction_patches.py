"""Friction patches (sim/physics/friction_patches.py): felt by the ground model on the floor (both
physics paths, the Stribeck law in closed form), seen through friction_at, validated."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import run_harpy
from test_dynamics import state

from harpy_control import RobotModel
from harpy_control.exceptions import ScenarioError
from sim.loop.perception import TerrainPerception
from sim.physics.dynamics import Dynamics
from sim.physics.friction_patches import FrictionPatch, parse_patches, patch_at
from sim.physics.ground import GroundModel, GroundParams
from sim.physics.kernels import STEP_KERNEL
from sim.physics.step_kernel import StepChecks
from sim.physics.terrain import Box, Terrain
from sim.scenario.loader import load_scenario, parse_scenario

ICE = FrictionPatch("ice", (-1.0, 1.0), (-1.0, 1.0), 0.3, 0.27)
RNG = np.random.default_rng(7)


def test_both_physics_paths_feel_the_patch(robot: RobotModel) -> None:
    """The fused evaluation and the readable two-call path agree on a patch, and both
    differ from the plain floor."""
    params = GroundParams()
    on = Dynamics(robot, Terrain(patches=[ICE]), GroundModel(params))
    off = Dynamics(robot, Terrain(), GroundModel(params))
    q, v = state(robot, 0.002)
    bristle = RNG.normal(scale=2e-4, size=(2, 2))
    tau = np.zeros(robot.nv)
    a, zdot = on.evaluate(q, v, bristle.ravel(), tau.copy())
    fused = on.last_contacts(zdot)
    cs = on.contacts(q, v, bristle)
    np.testing.assert_allclose(fused.force, cs.force, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(fused.bristle_rate, cs.bristle_rate, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(a, on.acceleration(q, v, tau[6:], np.zeros((2, 3)), cs.force))
    _, zd_off = off.evaluate(q, v, bristle.ravel(), tau.copy())
    assert np.abs(off.last_contacts(zd_off).force[:, :2] - fused.force[:, :2]).max() > 1e-3


def feet(path: str, robot: RobotModel, terrain: Terrain, ground: GroundModel, q, v, z):
    """The feet's contact state at ``(q, v, z)``, no input, on the ``path``'s evaluation:
    the Python reference's (:class:`Dynamics`) or the compiled kernel's."""
    if path == "python":
        dyn = Dynamics(robot, terrain, ground)
        _, zdot = dyn.evaluate(q, v, z, np.zeros(robot.nv))
        return dyn.last_contacts(zdot)
    if STEP_KERNEL.error() is not None:
        pytest.skip(f"compiled kernel not built: {STEP_KERNEL.error()}")
    from sim.physics.compiled_kernel import CompiledStepKernel

    checks = StepChecks(200.0, 0.25, 0.6)
    k = CompiledStepKernel(robot, terrain, ground, 5e-4, robot.params.effort_limits, checks)
    return k.evaluate(q, v, z, np.zeros(robot.nv - 6))[2]


@pytest.mark.parametrize("path", ["python", "compiled"])
@pytest.mark.parametrize("speed", [0.005, 0.05, 0.5])
def test_a_foot_sliding_on_the_patch_meets_its_stribeck_law(robot: RobotModel, speed, path) -> None:
    """Sliding steadily (bristle at its steady deflection ``g(v) / sigma_0``), the friction
    on the patch is ``-(mu_c + (mu_s - mu_c) exp(-(v/v_s)^2)) f_n - mu_v v`` with the patch's
    coefficients (closed form, eq:ground_model), on both physics paths."""
    base = GroundParams()
    q, v = state(robot, 0.002)
    v[:] = 0.0
    v[0] = speed  # the whole robot slides along x: both feet at the base's speed
    patch = ICE.ground(base)
    g = patch.mu_c + (patch.mu_s - patch.mu_c) * math.exp(-((speed / patch.v_s) ** 2))
    bristle = np.array([[g / patch.sigma0, 0.0], [g / patch.sigma0, 0.0]])
    cs = feet(path, robot, Terrain(patches=[ICE]), GroundModel(base), q, v, bristle.ravel())
    np.testing.assert_allclose(cs.bristle_rate[:, 0], 0.0, atol=1e-12)
    for k in range(2):
        fn = cs.normal_force[k]
        assert cs.force[k, 0] == pytest.approx(-g * fn - base.mu_v * speed, rel=1e-12)


def test_friction_at_reads_the_patch_on_the_floor_only() -> None:
    box = Box((0.5, 0.0, 0.05), (0.2, 0.2, 0.1))
    view = TerrainPerception(Terrain([box], [ICE]), GroundParams())
    assert view.friction_at(0.0, 0.0).mu_s == 0.3 and view.friction_at(0.0, 0.0).mu_c == 0.27
    assert view.friction_at(2.0, 0.0).mu_s == 0.6  # off the patch: the floor's
    assert view.friction_at(0.5, 0.0).mu_s == 0.6  # a box top on the patch: the ground's


def test_the_last_listed_patch_is_on_top() -> None:
    wet = FrictionPatch("wet", (0.0, 2.0), (-1.0, 1.0), 0.4, 0.35)
    assert patch_at([ICE, wet], 0.5, 0.0) is wet
    assert patch_at([ICE, wet], -0.5, 0.0) is ICE
    assert patch_at([ICE, wet], 3.0, 0.0) is None


def test_a_scenario_patch_reaches_the_terrain() -> None:
    scenario = load_scenario("ice")
    (patch,) = scenario.terrain.patches
    assert patch.name == "ice" and patch.mu_s == 0.3 and patch.mu_c == 0.27


GOOD = {"name": "ice", "x": [2.0, 3.5], "y": [-1.0, 1.0], "mu_s": 0.3, "mu_c": 0.27}


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"friction": 0.3}, "unknown key"),
        ({"x": [2.0]}, "x = [2.0] must be a list of 2 numbers"),
        ({"y": [1.0, -1.0]}, "low < high"),
        ({"mu_s": 0.0}, "mu_s = 0.0 must be in (0, 2]"),
        ({"mu_s": 2.5}, "must be in (0, 2]"),
        ({"mu_c": -0.1}, "mu_c = -0.1"),
        ({"mu_c": 0.5}, "exceeds mu_s"),
        ({"mu_s": "high"}, "mu_s = 'high'"),
    ],
)
def test_bad_patch_entries_are_refused(change, needle) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_patches([{**GOOD, **change}])
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_a_missing_key_is_named() -> None:
    entry = dict(GOOD)
    del entry["mu_c"]
    with pytest.raises(ScenarioError, match=r"missing key\(s\) \['mu_c'\]"):
        parse_scenario({"terrain": {"patches": [entry]}, "controllers": [{"spec": "x"}]})


def test_the_cli_refuses_a_bad_patch_with_one_line(tmp_path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(
        'name = "bad"\n[[controllers]]\nspec = "standing_pd"\n'
        "[[terrain.patches]]\nx = [0.0, 1.0]\ny = [-1.0, 1.0]\nmu_s = 3.0\nmu_c = 0.2\n"
    )
    proc = run_harpy("run", str(path), "--duration", "0.1", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "terrain patch 'patch0': mu_s = 3.0" in lines[0]


@pytest.mark.parametrize("path", ["python", "compiled"])
def test_a_patch_under_one_foot_is_felt_by_that_foot_only(robot: RobotModel, path) -> None:
    """A patch ahead of the robot's origin and to its left, the robot moved onto it: the
    left foot (y > 0) slides on ice at its steady deflection, the right one on the floor;
    each feels its own surface's Stribeck law (the patch is found at the foot's x and y)."""
    half = FrictionPatch("left", (0.5, 1.0), (0.0, 1.0), 0.3, 0.27)
    base = GroundParams()
    q, v = state(robot, 0.002)
    q[0] = 0.7  # the robot's origin over the patch's x range
    v[:] = 0.0
    v[0] = 0.05
    feet_y = robot.frame_positions(q, robot.foot_ids)[:, 1]
    left = int(np.argmax(feet_y))
    assert feet_y[left] > 0.0 > feet_y[1 - left]
    bristle = np.zeros((2, 2))
    cs = feet(path, robot, Terrain(patches=[half]), GroundModel(base), q, v, bristle.ravel())
    for k, params in ((left, half.ground(base)), (1 - left, base)):
        g = params.mu_c + (params.mu_s - params.mu_c) * math.exp(-((0.05 / params.v_s) ** 2))
        steady = g / params.sigma0
        at_steady = feet(
            path, robot, Terrain(patches=[half]), GroundModel(base), q, v,
            np.array([[steady, 0.0]] * 2).ravel(),
        )  # fmt: skip
        fn = at_steady.normal_force[k]
        assert at_steady.force[k, 0] == pytest.approx(-g * fn - base.mu_v * 0.05, rel=1e-9)
    assert cs.normal_force.min() > 0.0  # both feet pressed in
