"""The compiled leg IK (``kernel/ik/leg_ik.cpp``) against the Python IK, its oracle
(:meth:`LegIK.solve_python`, whose laws ``tests/robot/test_inverse_kinematics.py`` checks step by
step): the same joints, error, iterations and Jacobian bit for bit, on random targets
(reachable and not), starts inside and outside the limits, joints on their limits, every
setting of the solver, other URDFs and a walk's whole record; a NaN target or start
raises as the Python does; and the choice of IK (``HARPY_IK``), with the fallbacks."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from conftest import run_scenario

from harpy_control import RobotModel, backend
from harpy_control.exceptions import ScenarioError
from harpy_control.robot import leg_ik as ik_module
from harpy_control.robot.leg_ik import IK, IK_ENV, LegIK
from sim.sweep.urdf_scaling import scale_urdf

_ERROR = IK.error()
needs_kernel = pytest.mark.skipif(
    _ERROR is not None, reason=f"the compiled leg IK is not built here ({_ERROR})"
)


def _same(a, b) -> bool:
    return (
        np.array_equal(a.joints, b.joints)
        and np.array_equal(a.jacobian, b.jacobian)
        and a.error == b.error
        and a.iterations == b.iterations
        and a.reachable == b.reachable
    )


def _cases(robot: RobotModel, ik: LegIK, count: int, seed: int):
    """(leg, target, start): targets about each foot's reach (some beyond it), starts
    anywhere within the limits and 0.5 rad past them, and starts with a joint on a limit."""
    rng = np.random.default_rng(seed)
    for n in range(count):
        leg = n % 2
        reach = float(np.linalg.norm(ik.foot_position(leg, np.zeros(3))))  # joints at zero
        bounds = np.array(ik._bounds[leg])
        lo, hi = bounds[:, 0], bounds[:, 1]
        start = rng.uniform(lo - 0.5, hi + 0.5)
        if n % 3 == 0:  # one joint on a limit
            j = rng.integers(3)
            start[j] = (lo, hi)[int(rng.integers(2))][j]
        target = rng.uniform([-reach, -reach, -1.4 * reach], [reach, reach, 0.2 * reach])
        yield leg, target, start


@needs_kernel
@pytest.mark.parametrize(
    "settings",
    [
        {},
        {"damping": 5e-2},
        {"max_iterations": 1},
        {"max_iterations": 2},
        {"tolerance": 1e-4, "max_iterations": 7},
        {"max_step": 10.0},
        {"max_step": 1e-3, "max_iterations": 200},
    ],
    ids=lambda s: ",".join(f"{k}={v}" for k, v in s.items()) or "defaults",
)
def test_the_compiled_ik_is_the_python_ik_bit_for_bit(robot: RobotModel, settings) -> None:
    max_step = settings.pop("max_step", None)
    ik = LegIK(robot, backend="compiled", **settings)
    if max_step is not None:
        ik.max_step = max_step
    assert ik.compiled
    reached = 0
    for leg, target, start in _cases(robot, ik, 300, seed=len(settings)):
        compiled, python = ik.solve(leg, target, start), ik.solve_python(leg, target, start)
        assert _same(compiled, python), (leg, target, start)
        reached += python.reachable
    assert reached < 300
    if ik.max_iterations >= 50:  # both kinds of target were met
        assert reached > 0


@needs_kernel
def test_a_nan_target_or_start_raises_as_in_python(robot: RobotModel) -> None:
    """A NaN target makes the first step NaN, and a NaN start the first Jacobian: the
    damped system is then non-finite, and both IKs raise numpy's LinAlgError."""
    ik = LegIK(robot, backend="compiled")
    for solve in (ik.solve, ik.solve_python):
        for target, start in (
            (np.array([np.nan, 0.0, -0.5]), np.array([0.0, -0.5, 1.0])),
            (np.array([0.0, -0.08, -0.5]), np.array([np.nan, 0.0, 1.0])),
        ):
            with pytest.raises(np.linalg.LinAlgError, match=r"singular 3x3 matrix .*nan"):
                solve(1, target, start)


@needs_kernel
@pytest.mark.parametrize("source", ["bolt", "longer_thighs"])
def test_on_other_urdfs_too(source: str) -> None:
    """Another robot (Bolt, its joints in another order of the model) and Harpy with 30 %
    longer thighs: the compiled IK builds its model from that URDF and matches the Python."""
    if source == "bolt":
        robot = RobotModel.load(robot="bolt")
    else:
        robot = RobotModel(scale_urdf(RobotModel.load().urdf_text, [("length", "thigh", 1.3)]))
    ik = LegIK(robot, backend="compiled")
    for leg, target, start in _cases(robot, ik, 200, seed=7):
        assert _same(ik.solve(leg, target, start), ik.solve_python(leg, target, start))


@needs_kernel
def test_a_walk_records_the_same_on_either_ik(monkeypatch) -> None:
    """The first 2 s of ``walk`` (its stand and three steps; the walking controller solves
    both legs at every tick) give the same record, bit for bit, on either IK."""
    records = []
    for choice in ("python", "compiled"):
        monkeypatch.setenv(IK_ENV, choice)
        records.append(run_scenario("walk", 2.0)[0])
    python, compiled = records
    assert python.status == compiled.status == "ok"
    assert float(np.max(python.signals["cycle"])) >= 2.0
    timing = {k for k in python.arrays if k.endswith("_us")}
    assert set(python.arrays) == set(compiled.arrays)
    for key in set(python.arrays) - timing:
        np.testing.assert_array_equal(python[key], compiled[key], err_msg=key)


@needs_kernel
def test_harpy_ik_chooses_the_ik(robot: RobotModel, monkeypatch) -> None:
    """``HARPY_IK``: compiled by default where built, ``python`` forces the Python; the
    argument wins over the variable; another value names the problem."""
    monkeypatch.delenv(IK_ENV, raising=False)
    assert LegIK(robot).compiled
    monkeypatch.setenv(IK_ENV, "python")
    assert not LegIK(robot).compiled
    assert LegIK(robot, backend="compiled").compiled
    monkeypatch.setenv(IK_ENV, " Compiled")
    assert LegIK(robot).compiled
    monkeypatch.setenv(IK_ENV, "fortran")
    with pytest.raises(ScenarioError, match="HARPY_IK.*'fortran'.*expected 'python'"):
        LegIK(robot)


@needs_kernel
def test_a_model_changed_after_loading_runs_the_python_ik(caplog, monkeypatch) -> None:
    """The compiled IK builds its model from the URDF text: where ``robot.model`` was
    changed since (a longer shank), ``auto`` runs the Python IK with a logged warning that
    says so, and ``compiled`` refuses with a message that says why."""
    monkeypatch.delenv(IK_ENV, raising=False)
    robot = RobotModel.load()
    knee = robot.model.getJointId(robot.model.names[robot.params.legs[0].v_index[2] - 5])
    robot.model.jointPlacements[knee].translation[2] -= 0.05
    with caplog.at_level(logging.WARNING, logger=ik_module.__name__):
        ik = LegIK(robot)
    assert not ik.compiled
    assert "compiled leg IK: the robot's model is not the one its URDF text builds" in caplog.text
    assert caplog.text.rstrip().endswith("; the IK runs in Python")
    with pytest.raises(ScenarioError, match="HARPY_IK=compiled: the robot's model is not"):
        LegIK(robot, backend="compiled")


def test_without_the_module_the_python_ik_runs(robot: RobotModel, monkeypatch, capsys) -> None:
    """Where the module is not built: ``auto`` runs the Python IK with one line on stderr
    that says so, and ``compiled`` is a one-line error that says why."""
    monkeypatch.setattr(IK, "_load", lambda: None)
    monkeypatch.setattr(IK, "_error", "No module named 'harpy_control.robot._harpy_ik'")
    monkeypatch.delenv("HARPY_IK", raising=False)
    monkeypatch.setattr(backend, "_TOLD", set())  # nothing said yet in this process
    ik = LegIK(robot, backend="auto")
    notice = capsys.readouterr().err.splitlines()  # one line, naming the twin
    assert len(notice) == 1 and "compiled leg IK unavailable" in notice[0]
    assert "Python path" in notice[0]
    LegIK(robot, backend="auto")
    assert capsys.readouterr().err == ""  # said once
    assert not ik.compiled and ik.kernel is None
    res = ik.solve(0, np.array([0.0, 0.08, -0.5]), np.array([0.0, -0.5, 1.0]))
    assert res.reachable
    expected = "backend=compiled, but the compiled leg IK does not load: .*_harpy_ik"
    with pytest.raises(ScenarioError, match=expected) as error:
        LegIK(robot, backend="compiled")
    assert "\n" not in str(error.value)


@needs_kernel
def test_the_compiled_ik_refuses_arrays_of_the_wrong_size(robot: RobotModel) -> None:
    """Two joints, or a leg the robot does not have: an error, not a read past the array."""
    ik = LegIK(robot, backend="compiled")
    with pytest.raises(ValueError, match="three entries"):
        ik.kernel.foot(0, np.zeros(2))
    with pytest.raises(ValueError, match="three entries"):
        ik.solve(0, np.zeros(2), np.zeros(3))
    with pytest.raises(IndexError, match="no such leg"):
        ik.solve(2, np.zeros(3), np.zeros(3))
