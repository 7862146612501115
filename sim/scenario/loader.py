"""Scenarios: TOML files that say what to run.

A scenario is found by name in ``sim/scenario/builtin/NAME.toml`` or given as a path. Every key is
checked; an unknown key or a wrong type is a :class:`ScenarioError` that names it::

    name = "stand"
    duration = 2.0            # [s]
    dt = 0.0005               # [s], RK4 step
    cycle_period = 0.75       # [s], one gait cycle (for cycles_completed)

    [initial]
    posture = "controller"    # the first controller's initial posture ("standing": the
                              # standing posture at foot_height)
    foot_height = -0.60       # [m] foot below the hip frontal joint, for the paper's leg
                              # (scaled by the robot's leg length over it)
    base_xy = [0.0, 0.0]      # [m]
    base_yaw = 0.0            # [rad]
    base_velocity = [0.0, 0.0, 0.0]   # [m/s], world frame
    drop_height = 0.0         # [m] above the resting height (0: start at rest on the ground)

    [ground]                  # any GroundParams field
    mu_s = 0.6

    [[terrain.boxes]]
    name = "obstacle"
    center = [1.0, 0.0, 0.1]
    size = [0.2, 1.0, 0.2]

    [plot]
    window = [2.0, 4.0]       # [s], Fig. 5's panel (c) (default: automatic)
    [[terrain.patches]]       # ground with its own friction (sim/physics/friction_patches.py)
    name = "ice"
    x = [2.0, 3.5]
    y = [-1.0, 1.0]
    mu_s = 0.3
    mu_c = 0.27

    [[disturbances]]          # a push (sim/physics/disturbances.py)
    t = 3.0
    duration = 0.1
    force = [0.0, 20.0, 0.0]
    link = "torso"

    [[controllers]]
    spec = "standing_pd"      # registered name, entry point, module:Class or file.py:Class
    [controllers.params]
    foot_height = -0.60

    seed = 0                  # the run's seed (its sensor noise)
    [[faults]]                # thruster faults: sim/loop/faults.py
    thruster = "left"
    t = 2.0
    scale = 0.0
    [noise]                   # sensor noise on what controllers observe: sim/loop/noise.py
    base_rate = 0.05
    [thrusters]               # how the thrusters respond: harpy_control/robot/thrusters.py
    time_constant_s = 0.05    # [s], first-order response (0: none)
    rate_limit_n_per_s = 400  # [N/s] (inf: none)
    vectoring_deg = 30        # cone about the thrust axis (180: any direction)
    min_force = 0.0           # [N], <= 0: how hard it pulls back (0: it only pushes)
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from harpy_control.control.contract import Controller
from harpy_control.control.registry import make_controller, resolve_controller
from harpy_control.control.standing import standing_posture
from harpy_control.control.tuning import RobotTuning, merged
from harpy_control.exceptions import HarpyError, ScenarioError
from harpy_control.robot.model import RobotModel
from harpy_control.robot.thrusters import parse_thruster_table
from harpy_control.walking.bezier_gait import PAPER_LEG_LENGTH, leg_scale
from sim.loop.faults import ThrusterFault, parse_faults
from sim.loop.noise import SensorNoise, parse_noise
from sim.physics.disturbances import Disturbance, parse_disturbances
from sim.physics.friction_patches import FrictionPatch, parse_patches
from sim.physics.ground import GroundParams
from sim.physics.terrain import Box, Terrain

if TYPE_CHECKING:
    from sim.loop.simulator import Simulator

__all__ = [
    "SCENARIO_DIR",
    "ControllerSpec",
    "InitialState",
    "Scenario",
    "builtin_scenario_names",
    "load_scenario",
]

SCENARIO_DIR = Path(__file__).resolve().parent / "builtin"
_TOP_KEYS = {
    "name",
    "description",
    "duration",
    "dt",
    "cycle_period",
    "initial",
    "ground",
    "terrain",
    "controllers",
    "plot",
    "seed",
    "faults",
    "noise",
    "disturbances",
    "thrusters",
}
_INITIAL_KEYS = {"posture", "foot_height", "base_xy", "base_yaw", "base_velocity", "drop_height"}
_POSTURES = {"controller", "standing"}


@dataclass(frozen=True)
class ControllerSpec:
    """A controller to build: its spec string and keyword parameters."""

    spec: str
    params: dict[str, Any] = field(default_factory=dict)

    def build(self) -> Controller:
        return make_controller(self.spec, self.params)


@dataclass(frozen=True)
class InitialState:
    """Where the robot starts (see the module docstring for the keys)."""

    posture: str = "controller"
    foot_height: float = -0.60
    base_xy: tuple[float, float] = (0.0, 0.0)
    base_yaw: float = 0.0
    base_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drop_height: float = 0.0

    def state(
        self,
        robot: RobotModel,
        ground: GroundParams,
        controllers: Sequence[Controller] = (),
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(q0, v0)``: the posture, with the lowest foot pressed into the ground by exactly
        the static penetration ``m g / (n_feet k)`` (plus ``drop_height``).

        ``posture = "controller"`` takes the first controller's
        :meth:`~harpy_control.control.contract.Controller.initial_posture`, and falls back to the
        standing posture at ``foot_height``.
        """
        joints = None
        if self.posture == "controller":
            for c in controllers:
                joints = c.initial_posture(robot)
                if joints is not None:
                    break
        if joints is None:
            scale = leg_scale(robot, PAPER_LEG_LENGTH)  # foot_height is for the paper's leg
            joints = standing_posture(robot, scale * self.foot_height)
        q = robot.configuration((0.0, 0.0, 0.0), (0.0, 0.0, self.base_yaw), joints)
        feet = robot.frame_positions(q, robot.foot_ids)
        weight = robot.params.total_mass * robot.params.gravity
        penetration = weight / (len(robot.foot_ids) * ground.k)
        q[0] = self.base_xy[0]
        q[1] = self.base_xy[1]
        q[2] = -float(feet[:, 2].min()) - penetration + self.drop_height
        v = np.zeros(robot.nv)
        yaw = pin.rpy.rpyToMatrix(0.0, 0.0, self.base_yaw)
        v[:3] = yaw.T @ np.asarray(self.base_velocity, dtype=float)  # base-frame linear velocity
        return q, v


@dataclass(frozen=True)
class Scenario:
    """A validated scenario."""

    name: str
    duration: float
    dt: float
    cycle_period: float
    initial: InitialState
    ground: GroundParams
    terrain: Terrain
    controllers: tuple[ControllerSpec, ...]
    raw: dict[str, Any]
    description: str = ""
    seed: int = 0  # the run's seed (sensor noise draws from it)
    faults: tuple[ThrusterFault, ...] = ()  # sim/loop/faults.py
    noise: SensorNoise | None = None  # sim/loop/noise.py
    disturbances: tuple[Disturbance, ...] = ()
    # how the thrusters respond (harpy_control/robot/thrusters.py); empty: the ideal thruster
    thrusters: dict[str, Any] = field(default_factory=dict)

    def build_controllers(self) -> list[Controller]:
        return [c.build() for c in self.controllers]

    def simulator(
        self, robot: RobotModel, controllers: Sequence[Controller], backend: str | None = None
    ) -> Simulator:
        """The loop of this scenario on ``robot``: its terrain, ground, step, pushes,
        faults, noise and seed (what ``harpy run`` and ``harpy sweep`` simulate), on the
        step kernel ``backend`` chooses (:class:`~sim.loop.simulator.Simulator`)."""
        from sim.loop.simulator import Simulator

        return Simulator(
            robot, list(controllers), self.terrain, self.ground, dt=self.dt,
            faults=self.faults, noise=self.noise, seed=self.seed,
            disturbances=self.disturbances, backend=backend,
        )  # fmt: skip


def _number(value: Any, where: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(f"{where} = {value!r} must be a finite number")
    if positive and value <= 0:
        raise ScenarioError(f"{where} = {value!r} must be positive")
    return float(value)


def _vector(value: Any, size: int, where: str) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != size:
        raise ScenarioError(f"{where} = {value!r} must be a list of {size} numbers")
    return tuple(_number(x, f"{where}[{i}]") for i, x in enumerate(value))


def _table(value: Any, where: str, allowed: set[str]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ScenarioError(f"[{where}] must be a table")
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise ScenarioError(f"[{where}]: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    return value


def parse_scenario(raw: dict[str, Any], origin: str = "<dict>") -> Scenario:
    """Validate a scenario dict (as read from TOML).

    Raises:
        ScenarioError: Naming the key at fault.
    """
    _table(raw, origin, _TOP_KEYS)
    name, duration, dt, cycle = _name_and_timing(raw, origin)
    initial = _parse_initial(raw)
    ground = _parse_ground(raw)
    boxes, patches = _parse_terrain(raw)
    _check_plot(raw)
    controllers = _parse_controllers(raw)

    return Scenario(
        name=name,
        duration=duration,
        dt=dt,
        cycle_period=cycle,
        initial=initial,
        ground=ground,
        terrain=Terrain(boxes, patches),
        controllers=tuple(controllers),
        raw=raw,
        description=str(raw.get("description", "")),
        seed=_seed(raw.get("seed", 0)),
        faults=parse_faults(raw.get("faults", [])),
        noise=parse_noise(raw.get("noise")),
        disturbances=parse_disturbances(raw.get("disturbances", [])),
        thrusters=_parse_thrusters(raw),
    )


def _parse_thrusters(raw: dict[str, Any]) -> dict[str, Any]:
    """The ``[thrusters]`` table, its keys and values checked (the reverse limit against
    each thruster's own when the robot is known: :func:`sim.scenario.run.prepare_run`)."""
    table = raw.get("thrusters", {})
    parse_thruster_table(table, (math.inf,))  # one line naming a bad key or value
    return dict(table)


def _name_and_timing(raw: dict[str, Any], origin: str) -> tuple[str, float, float, float]:
    """A scenario's name (its file's stem by default), duration, step and cycle period.

    Args:
        raw: The scenario dict.
        origin: Where it came from (its file); the default name and the messages.

    Returns:
        The name, the duration [s], the RK4 step ``dt`` [s] and the gait cycle period [s].

    Raises:
        ScenarioError: The name is not a string, a time is not a positive number, or ``dt``
            is too large for the ground contact.
    """
    name = raw.get("name", Path(origin).stem)
    if not isinstance(name, str):
        raise ScenarioError(f"{origin}: name must be a string")
    duration = _number(raw.get("duration", 2.0), "duration", positive=True)
    dt = _number(raw.get("dt", 5e-4), "dt", positive=True)
    if dt > 0.01:
        raise ScenarioError(f"dt = {dt} s is too large for the ground contact (max 0.01 s)")
    cycle = _number(raw.get("cycle_period", 0.75), "cycle_period", positive=True)
    return name, duration, dt, cycle


def _parse_initial(raw: dict[str, Any]) -> InitialState:
    """The scenario's ``[initial]`` table, checked, as the state the robot starts from.

    Raises:
        ScenarioError: An unknown key or posture, or a value of the wrong type.
    """
    ini = _table(raw.get("initial", {}), "initial", _INITIAL_KEYS)
    posture = ini.get("posture", "controller")
    if posture not in _POSTURES:
        raise ScenarioError(f"initial.posture = {posture!r}; available: {sorted(_POSTURES)}")
    return InitialState(
        posture=posture,
        foot_height=_number(ini.get("foot_height", -0.60), "initial.foot_height"),
        base_xy=_vector(ini.get("base_xy", [0.0, 0.0]), 2, "initial.base_xy"),  # type: ignore[arg-type]
        base_yaw=_number(ini.get("base_yaw", 0.0), "initial.base_yaw"),
        base_velocity=_vector(
            ini.get("base_velocity", [0.0, 0.0, 0.0]), 3, "initial.base_velocity"
        ),  # type: ignore[arg-type]
        drop_height=_number(ini.get("drop_height", 0.0), "initial.drop_height"),
    )


def _parse_ground(raw: dict[str, Any]) -> GroundParams:
    """The scenario's ``[ground]`` table, checked, as the ground model's parameters.

    Raises:
        ScenarioError: A key that is no :class:`GroundParams` field, or a value that is not
            a finite number.
    """
    ground_keys = {f.name for f in fields(GroundParams)}
    ground_raw = _table(raw.get("ground", {}), "ground", ground_keys)
    return GroundParams(**{k: _number(v, f"ground.{k}") for k, v in ground_raw.items()})


def _parse_terrain(raw: dict[str, Any]) -> tuple[list[Box], tuple[FrictionPatch, ...]]:
    """The scenario's ``[terrain]`` table, checked: its obstacle boxes and friction patches.

    Returns:
        The boxes and the friction patches.

    Raises:
        ScenarioError: An unknown key, or a malformed box or patch.
    """
    terrain_raw = _table(raw.get("terrain", {}), "terrain", {"boxes", "patches"})
    patches = parse_patches(terrain_raw.get("patches", []))
    boxes_raw = terrain_raw.get("boxes", [])
    if not isinstance(boxes_raw, list):
        raise ScenarioError("terrain.boxes must be an array of tables")
    boxes = []
    for i, b in enumerate(boxes_raw):
        where = f"terrain.boxes[{i}]"
        b = _table(b, where, {"name", "center", "size", "walkable"})
        walkable = b.get("walkable", False)
        if not isinstance(walkable, bool):
            raise ScenarioError(f"{where}.walkable = {walkable!r} must be true or false")
        boxes.append(
            Box(
                center=_vector(b.get("center"), 3, f"{where}.center"),  # type: ignore[arg-type]
                size=_vector(b.get("size"), 3, f"{where}.size"),  # type: ignore[arg-type]
                name=str(b.get("name", f"box{i}")),
                walkable=walkable,
            )
        )
    return boxes, patches


def _check_plot(raw: dict[str, Any]) -> None:
    """Check the scenario's ``[plot]`` table (read by viz, for Fig. 5).

    Raises:
        ScenarioError: An unknown key, or a ``window`` that is not ``0 <= t0 < t1`` [s].
    """
    plot_raw = _table(raw.get("plot", {}), "plot", {"window"})  # read by viz (Fig. 5)
    if "window" in plot_raw:
        t0, t1 = _vector(plot_raw["window"], 2, "plot.window")
        if not 0.0 <= t0 < t1:
            raise ScenarioError(f"plot.window = {plot_raw['window']!r} needs 0 <= t0 < t1 [s]")


def _parse_controllers(raw: dict[str, Any]) -> list[ControllerSpec]:
    """The scenario's ``[[controllers]]``, checked, as specs to build.

    Raises:
        ScenarioError: No controller, an unknown key, or a spec or params of the wrong type.
    """
    ctrl_raw = raw.get("controllers", [])
    if not isinstance(ctrl_raw, list) or not ctrl_raw:
        raise ScenarioError("scenario needs at least one [[controllers]] entry")
    controllers = []
    for i, c in enumerate(ctrl_raw):
        c = _table(c, f"controllers[{i}]", {"spec", "params"})
        spec = c.get("spec")
        if not isinstance(spec, str) or not spec:
            raise ScenarioError(f"controllers[{i}].spec must be a non-empty string")
        params = c.get("params", {})
        if not isinstance(params, dict):
            raise ScenarioError(f"controllers[{i}].params must be a table")
        controllers.append(ControllerSpec(spec, dict(params)))
    return controllers


def _seed(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**63:
        raise ScenarioError(f"seed = {value!r} must be an integer in [0, 2^63)")
    return value


def builtin_scenario_names() -> list[str]:
    """The built-in scenarios' names (the files of :data:`SCENARIO_DIR`), sorted."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def _scenario_path(name_or_path: str | Path, relative_to: Path | None = None) -> Path:
    """The file of a built-in scenario name or of a path (relative to ``relative_to``)."""
    path = Path(name_or_path)
    if relative_to is not None and path.suffix and not path.is_absolute():
        path = relative_to / path
    if not path.suffix and not path.exists():
        path = SCENARIO_DIR / f"{name_or_path}.toml"
        if not path.is_file():
            names = builtin_scenario_names()
            raise ScenarioError(f"no scenario '{name_or_path}'; built-in scenarios: {names}")
    return path


def _read_raw(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A scenario file's tables, with its ``base`` (another scenario, by name or by a path
    relative to the file) underneath: a variant names what it changes, nothing else."""
    if path.resolve() in chain:
        cycle = " -> ".join(str(p) for p in (*chain, path.resolve()))
        raise ScenarioError(f"scenario '{path}': its bases form a cycle ({cycle})")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario '{path}': {exc.strerror}") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"scenario '{path}' is not valid TOML: {exc}") from exc
    base = raw.pop("base", None)
    if base is not None:
        if not isinstance(base, str) or not base:
            raise ScenarioError(f"scenario '{path}': base must be a scenario's name or path")
        below = _read_raw(_scenario_path(base, path.parent), (*chain, path.resolve()))
        raw = merged(below, raw)
    return raw


def load_scenario(name_or_path: str | Path, tuning: RobotTuning | None = None) -> Scenario:
    """Load a built-in scenario by name, or a TOML file by path, for a robot.

    A file may start from another scenario: ``base = "paper"`` (or a path relative to the
    file) takes that scenario's tables, and the file's own replace or extend them (tables
    merged key by key; arrays, such as ``[[disturbances]]``, replaced).

    The robot's tuned parameters go underneath the scenario's
    (:mod:`harpy_control.control.tuning`, layers 2-3): a controller's parameters are the
    robot's table for its registered name, with the scenario's over them; the robot's
    ``[ground]`` under the scenario's. Neither depends on the scenario's name (nor its
    bases'): a copy of a scenario under another name loads to the same. The raw dict (the
    record's scenario) holds what runs.

    Args:
        name_or_path: A built-in scenario's name or a TOML path.
        tuning: The robot's file (:func:`~harpy_control.control.tuning.robot_params`);
            ``None``: the default robot's (Harpy's); ``RobotTuning()``: the scenario alone.

    Raises:
        ScenarioError: Not found, not TOML, or invalid; a cycle of bases.
    """
    path = _scenario_path(name_or_path)
    raw = _read_raw(path)
    if tuning is None:
        from harpy_control.control.tuning import robot_params

        tuning = robot_params()
    return parse_scenario(_tuned(raw, tuning), str(path))


def _tuned(raw: dict[str, Any], tuning: RobotTuning) -> dict[str, Any]:
    """``raw`` over the robot's tuned parameters (see :func:`load_scenario`); an entry that
    is not well formed is left as it is, for :func:`parse_scenario` to name."""
    if not tuning:
        return raw
    raw = copy.deepcopy(raw)
    if tuning.ground:
        ground = raw.get("ground", {})
        raw["ground"] = merged(tuning.ground, ground) if isinstance(ground, dict) else ground
    if tuning.thrusters:
        own = raw.get("thrusters", {})
        raw["thrusters"] = merged(tuning.thrusters, own) if isinstance(own, dict) else own
    entries = raw.get("controllers")
    for entry in entries if isinstance(entries, list) else ():
        if not isinstance(entry, dict) or not isinstance(entry.get("spec"), str):
            continue
        params = entry.get("params", {})
        if not isinstance(params, dict):
            continue
        try:
            name = resolve_controller(entry["spec"]).name
        except HarpyError:
            continue  # named when the controllers are built
        tuned = tuning.controller_params(name, params)
        if tuned or "params" in entry:
            entry["params"] = tuned
    return raw
