"""The modules' old paths (from before the subpackages) and the model's old name still
work, as aliases of the new: the same module and class objects, with a warning that names
the new path."""

from __future__ import annotations

import importlib
import subprocess
import sys
from contextlib import nullcontext

import pytest

import harpy_control
from harpy_control.compat import MOVED


def test_an_old_module_path_is_the_new_module_with_a_warning() -> None:
    """Run in a fresh interpreter: the old path is imported once per process."""
    code = (
        "import warnings\n"
        "import harpy_control.walking.controller as new\n"
        "warnings.simplefilter('error')\n"
        "try:\n"
        "    import harpy_control.walking_controller\n"
        "except DeprecationWarning as w:\n"
        "    print(w)\n"
        "warnings.simplefilter('ignore')\n"
        "from harpy_control.walking_controller import WalkingController\n"
        "import sim.ground, sim.physics.ground, viz.html_export, viz.replay.html_export\n"
        "assert WalkingController is new.WalkingController\n"
        "assert sim.ground is sim.physics.ground\n"
        "assert sim.ground.__spec__.name == 'sim.physics.ground'\n"
        "assert viz.html_export is viz.replay.html_export\n"
        "print('same')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.splitlines() == [
        "'harpy_control.walking_controller' is now 'harpy_control.walking.controller'; "
        "the old path will go",
        "same",
    ]


@pytest.mark.parametrize("old", sorted(MOVED))
def test_every_old_path_of_harpy_control_imports(old: str) -> None:
    # an old path imported before (by another test) warns no second time
    fresh = old not in sys.modules
    with pytest.warns(DeprecationWarning, match=MOVED[old]) if fresh else nullcontext():
        module = importlib.import_module(old)
    assert module is importlib.import_module(MOVED[old])


def test_an_old_module_whose_path_is_now_a_package_forwards_its_names() -> None:
    """``sim.scenario`` was a module and is a package: its old names still come, with the
    warning, and its submodules still import."""
    import sim.scenario
    from sim.scenario.loader import load_scenario

    with pytest.warns(DeprecationWarning, match="'sim.scenario.load_scenario' is now"):
        assert sim.scenario.load_scenario is load_scenario
    from sim.scenario import metrics  # a submodule, not a forwarded name

    assert metrics.__name__ == "sim.scenario.metrics"
    with pytest.raises(AttributeError, match="has no attribute 'nosuch'"):
        sim.scenario.nosuch  # noqa: B018


def test_harpy_model_is_the_robot_model() -> None:
    assert harpy_control.HarpyModel is harpy_control.RobotModel
