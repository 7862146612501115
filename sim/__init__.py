"""The simulator: ground and terrain, RK4 on the manifold, the multi-rate loop, scenarios, CLI.

The API in two functions (:mod:`sim.api`), the ones ``harpy run`` and ``harpy sweep`` call
(``sim.sweep`` is the sweeps' subpackage, so the function is imported from ``sim.api``)::

    from sim.api import run, sweep

    result = run("walk", robot="bolt", duration=2.0, params=["walking.steps=2"])
    result.record.save("walk.npz")  # the record harpy run --log writes, bit for bit
    print(result.metrics["mean_forward_speed_mps"], result.status)

The subpackages: ``physics`` (ground, terrain, dynamics, RK4, the step kernels), ``loop`` (the
multi-rate loop, its faults, noise and perception), ``scenario`` (the TOML language, options,
metrics, the built-in scenarios, and :func:`run_scenario`, the one way a run is built, from
Python as by ``harpy run``), ``sweep`` (Dask sweeps); ``cli`` is the ``harpy`` command.
The modules' paths from before the subpackages still import (:mod:`harpy_control.compat`).

Names are imported on first use (``from sim import run`` loads the simulator; ``import
sim.cli`` alone loads nothing but the standard library, so that the ``harpy`` command
hears Ctrl-C from its first line on).
"""

from __future__ import annotations

import importlib
import importlib.abc
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sim.api import RunResult, run
    from sim.loop.simulator import SimulationLimits, Simulator
    from sim.physics.dynamics import ContactState, Dynamics
    from sim.physics.ground import GroundModel, GroundParams, stribeck_coefficient
    from sim.physics.integrator import rk4_step
    from sim.physics.terrain import GROUND, NO_CONTACT, Box, Contact, Terrain
    from sim.scenario.loader import Scenario, builtin_scenario_names, load_scenario, parse_scenario
    from sim.scenario.metrics import compute_metrics, write_metrics
    from sim.scenario.run import PreparedRun, prepare_run, run_scenario

__all__ = [
    "GROUND",
    "NO_CONTACT",
    "Box",
    "Contact",
    "ContactState",
    "Dynamics",
    "GroundModel",
    "GroundParams",
    "PreparedRun",
    "RunResult",
    "Scenario",
    "SimulationLimits",
    "Simulator",
    "Terrain",
    "builtin_scenario_names",
    "compute_metrics",
    "load_scenario",
    "parse_scenario",
    "prepare_run",
    "rk4_step",
    "run",
    "run_scenario",
    "stribeck_coefficient",
    "write_metrics",
]

_WHERE = {
    "RunResult": "sim.api",
    "run": "sim.api",
    "SimulationLimits": "sim.loop.simulator",
    "Simulator": "sim.loop.simulator",
    "ContactState": "sim.physics.dynamics",
    "Dynamics": "sim.physics.dynamics",
    "GroundModel": "sim.physics.ground",
    "GroundParams": "sim.physics.ground",
    "stribeck_coefficient": "sim.physics.ground",
    "rk4_step": "sim.physics.integrator",
    "GROUND": "sim.physics.terrain",
    "NO_CONTACT": "sim.physics.terrain",
    "Box": "sim.physics.terrain",
    "Contact": "sim.physics.terrain",
    "Terrain": "sim.physics.terrain",
    "Scenario": "sim.scenario.loader",
    "builtin_scenario_names": "sim.scenario.loader",
    "load_scenario": "sim.scenario.loader",
    "parse_scenario": "sim.scenario.loader",
    "compute_metrics": "sim.scenario.metrics",
    "write_metrics": "sim.scenario.metrics",
    "PreparedRun": "sim.scenario.run",
    "prepare_run": "sim.scenario.run",
    "run_scenario": "sim.scenario.run",
}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'sim' has no attribute '{name}'")
    return getattr(importlib.import_module(module), name)


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


_MOVED = {
    "sim.ground": "sim.physics.ground",
    "sim.terrain": "sim.physics.terrain",
    "sim.friction_patches": "sim.physics.friction_patches",
    "sim.dynamics": "sim.physics.dynamics",
    "sim.integrator": "sim.physics.integrator",
    "sim.stiff_step": "sim.physics.stiff_step",
    "sim.step_kernel": "sim.physics.step_kernel",
    "sim._kernel_py": "sim.physics.compiled_kernel",
    "sim.disturbances": "sim.physics.disturbances",
    "sim.simulator": "sim.loop.simulator",
    "sim.observer": "sim.loop.observer",
    "sim.perception": "sim.loop.perception",
    "sim.faults": "sim.loop.faults",
    "sim.noise": "sim.loop.noise",
    "sim.run_options": "sim.scenario.options",
    "sim.metrics": "sim.scenario.metrics",
    "sim.box_clearance": "sim.scenario.box_clearance",
    "sim.sweep_report": "sim.sweep.report",
    "sim.sweep_sample": "sim.sweep.sample",
    "sim.distributions": "sim.sweep.distributions",
    "sim.urdf_scaling": "sim.sweep.urdf_scaling",
}


class _OldPaths(importlib.abc.MetaPathFinder):
    """The old module paths of :data:`_MOVED`, handed on first use to
    :func:`harpy_control.compat.install_aliases` (which imports ``harpy_control``: not
    before an old path is asked for)."""

    def find_spec(self, fullname, path=None, target=None):  # noqa: ANN001 (importlib's API)
        if fullname not in _MOVED:
            return None
        from harpy_control.compat import install_aliases

        if self in sys.meta_path:
            sys.meta_path.remove(self)
        return install_aliases(_MOVED).find_spec(fullname, path, target)


sys.meta_path.append(_OldPaths())
