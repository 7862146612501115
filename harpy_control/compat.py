"""The modules' old paths, from before the packages had subpackages, as aliases of the new.

``import harpy_control.walking_controller`` (or ``sim.ground``, ``viz.html_export``) still
works: it imports the module at its new path (:data:`harpy_control.compat.MOVED` and the
tables of ``sim`` and ``viz``), warns once with :class:`DeprecationWarning` naming the new
path, and binds the old name to the same module object, so a class is the same class
under either name. Nothing is imported until an old name is asked for.

Three old modules' paths are now packages' (``sim.scenario``, ``sim.sweep``, ``viz.live``):
those packages forward the old module's names to its new path (:func:`forward_names`), so
``from sim.scenario import load_scenario`` works too, with the same warning.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from collections.abc import Callable, Mapping
from types import ModuleType
from typing import Any

__all__ = ["MOVED", "forward_names", "install_aliases"]

#: harpy_control's old module paths -> their new ones.
MOVED: dict[str, str] = {
    "harpy_control.atomic_file": "harpy_control.io.atomic_file",
    "harpy_control.record": "harpy_control.io.record",
    "harpy_control.interrupt": "harpy_control.io.signals",
    "harpy_control.compiled": "harpy_control.backend",
    "harpy_control.compiled_mpc": "harpy_control.flight.mpc",
    "harpy_control.linalg3": "harpy_control.numerics.linalg3",
    "harpy_control.profiles": "harpy_control.numerics.profiles",
    "harpy_control.robot_model": "harpy_control.robot.model",
    "harpy_control.robot_description": "harpy_control.robot.description",
    "harpy_control.urdf_validation": "harpy_control.robot.urdf_validation",
    "harpy_control.roles_overlay": "harpy_control.robot.overlay",
    "harpy_control.robot_library": "harpy_control.robot.library",
    "harpy_control.robot_params": "harpy_control.control.tuning",
    "harpy_control.link_geometry": "harpy_control.robot.link_geometry",
    "harpy_control.leg_kinematics": "harpy_control.robot.leg_kinematics",
    "harpy_control.inverse_kinematics": "harpy_control.robot.leg_ik",
    "harpy_control.controller": "harpy_control.control.contract",
    "harpy_control.registry": "harpy_control.control.registry",
    "harpy_control.supervisor": "harpy_control.control.supervisor",
    "harpy_control.standing_controller": "harpy_control.control.standing",
    "harpy_control.frontal_stabilizer": "harpy_control.control.frontal",
    "harpy_control.terrain_view": "harpy_control.control.terrain_view",
    "harpy_control.bezier_gait": "harpy_control.walking.bezier_gait",
    "harpy_control.step_clock": "harpy_control.walking.step_clock",
    "harpy_control.vlip": "harpy_control.walking.vlip",
    "harpy_control.walking_controller": "harpy_control.walking.controller",
    "harpy_control.reference_governor": "harpy_control.erg.governor",
    "harpy_control.grf_constraints": "harpy_control.erg.grf_constraints",
    "harpy_control.lean_constraints": "harpy_control.erg.lean_constraints",
    "harpy_control.support_phase_in": "harpy_control.erg.support_phase_in",
    "harpy_control.two_body_model": "harpy_control.flight.two_body_model",
    "harpy_control.flight_references": "harpy_control.flight.references",
    "harpy_control.mpc_condensing": "harpy_control.flight.condensing",
    "harpy_control.mpc_solvers": "harpy_control.flight.qp_solvers",
    "harpy_control.flight_mpc": "harpy_control.flight.mpc",
    "harpy_control.flight_controller": "harpy_control.flight.stack",
    "harpy_control.jump_planner": "harpy_control.flight.jump_planner",
    "harpy_control.jump_controller": "harpy_control.flight.jump",
}


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds an old module path and loads it as the module at its new path."""

    def __init__(self, moved: Mapping[str, str]) -> None:
        self.moved = dict(moved)

    def find_spec(self, fullname, path=None, target=None):  # noqa: ANN001 (importlib's API)
        if fullname not in self.moved:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        new = self.moved[spec.name]
        warnings.warn(
            f"'{spec.name}' is now '{new}'; the old path will go", DeprecationWarning, stacklevel=2
        )
        module = importlib.import_module(new)
        spec.loader_state = module.__spec__  # the import system sets the alias's over it
        return module

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run (the module at its new path is imported already) but to give the
        module its own spec back, which the import system set to the alias's."""
        module.__spec__ = module.__spec__.loader_state


def install_aliases(moved: Mapping[str, str]) -> importlib.abc.MetaPathFinder:
    """Make each old module path of ``moved`` import the module at its new path; the
    finder installed (on ``sys.meta_path``) is returned."""
    finder = _Alias(moved)
    sys.meta_path.append(finder)
    return finder


def forward_names(old: str, new: str) -> Callable[[str], Any]:
    """A module ``__getattr__`` for the package ``old`` that took an old module's path:
    the names of that module, now ``new``, with a warning; anything else is an
    ``AttributeError`` (so that a submodule of the package still imports)."""

    def __getattr__(name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(f"module {old!r} has no attribute {name!r}")
        try:
            value = getattr(importlib.import_module(new), name)
        except AttributeError:
            raise AttributeError(f"module {old!r} has no attribute {name!r}") from None
        warnings.warn(
            f"'{old}.{name}' is now '{new}.{name}'; the old path will go",
            DeprecationWarning,
            stacklevel=2,
        )
        return value

    return __getattr__


install_aliases(MOVED)
