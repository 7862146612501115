"""Shared fixtures: the robot, a standing state, and small fake controllers."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from processes import become_subreaper, descendants, kill_own

ROOT = Path(__file__).resolve().parent.parent

# The test folders mirror the packages; a test may take a helper from another folder's module
# by its name (the names are unique across folders), whichever folders are collected.
for _folder in sorted(Path(__file__).resolve().parent.iterdir()):
    if _folder.is_dir() and _folder.name.isidentifier() and str(_folder) not in sys.path:
        sys.path.append(str(_folder))


def _import_this_tree() -> None:
    """The tests import the package of the tree they sit in. A scikit-build-core editable
    install puts a finder first on ``sys.meta_path`` that maps the package's modules to the
    sources it was installed from; run from another copy (a worktree, the mutation tester's
    copy), that finder would test those sources instead. It is dropped unless it maps here
    (the copy's Python path then runs, its kernel not being built there)."""
    for finder in list(sys.meta_path):
        if type(finder).__name__ != "ScikitBuildRedirectingFinder":
            continue
        origin = getattr(finder, "known_source_files", {}).get("sim")
        if origin is None or Path(origin).resolve().parent.parent != ROOT:
            sys.meta_path.remove(finder)
            for name in [
                m for m in sys.modules if m.split(".")[0] in ("harpy_control", "sim", "viz")
            ]:
                del sys.modules[name]


_import_this_tree()

from harpy_control import RobotModel  # noqa: E402
from harpy_control.control.contract import Command, Controller, Observation  # noqa: E402
from sim.loop.simulator import Simulator  # noqa: E402
from sim.scenario.loader import load_scenario  # noqa: E402

URDF = ROOT / "urdf" / "harpy.urdf"
VIEWER_PATTERNS = ("viz.live.server", "meshcat.servers")
BROWSER_MARKER = "harpy-viz-test"  # in the --user-data-dir of every browser a test starts


def own_viewers_and_browsers() -> dict[int, str]:
    """Viewers and test browsers that this test run started and that are still running."""
    return {
        pid: cmd
        for pid, cmd in descendants().items()
        if any(p in cmd for p in VIEWER_PATTERNS) or ("chrom" in cmd and BROWSER_MARKER in cmd)
    }


@pytest.fixture(scope="session", autouse=True)
def own_cache_dir(tmp_path_factory):
    """The suite's runs keep their cache (:mod:`harpy_control.io.cache`) in a directory of
    its own, shared by its subprocesses, not in the user's."""
    before = os.environ.get("HARPY_CACHE_DIR")
    os.environ["HARPY_CACHE_DIR"] = str(tmp_path_factory.mktemp("harpy-cache"))
    yield
    if before is None:
        os.environ.pop("HARPY_CACHE_DIR", None)
    else:
        os.environ["HARPY_CACHE_DIR"] = before


@pytest.fixture(scope="session", autouse=True)
def no_leftover_viewer_processes():
    """After the run, no viewer or browser that a test started is left running.

    Only this run's own processes count (descendants of the pytest process, which adopts its
    orphans as a subreaper); a process someone else started is never looked at or signalled.
    """
    become_subreaper()
    yield
    deadline = time.monotonic() + 5.0
    left = own_viewers_and_browsers()
    while left and time.monotonic() < deadline:
        time.sleep(0.1)
        left = own_viewers_and_browsers()
    kill_own(left)
    assert not left, f"processes this run started are still running (now killed): {left}"


def run_harpy(
    *args: str,
    cwd: Path,
    timeout: float = 300,
    entry: Sequence[str] = ("-m", "sim.cli"),
    **kwargs,
) -> subprocess.CompletedProcess:
    """Run ``harpy ARGS`` (as ``python -m sim.cli``, or ``python ENTRY ARGS``) in ``cwd``,
    from this checkout, in a bare environment but for the step kernel's choice
    (``HARPY_KERNEL``, see :func:`kernel_path`)."""
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    for name in ("HARPY_KERNEL", "HARPY_CACHE_DIR"):
        if name in os.environ:
            env[name] = os.environ[name]
    return subprocess.run(
        [sys.executable, *entry, *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        **kwargs,
    )


#: What a test calls, itself or through its fixtures and its module's helpers, when it runs a
#: scenario or the ``harpy`` command: such a test is marked ``slow`` (``-m "not slow"`` is the
#: quick pass of the unit tests).
RUNS_A_SCENARIO = frozenset(
    {
        "run_harpy", "run_scenario", "Simulator", "simulator", "run_sweep", "run_sample",
        "simulate", "main", "subprocess",
    }
)  # fmt: skip


def _runs_a_scenario(code, globals_: dict, seen: set) -> bool:
    """Whether ``code`` (or a code object nested in it, or a function of the tests it
    names) names one of :data:`RUNS_A_SCENARIO`."""
    if code in seen:
        return False
    seen.add(code)
    for name in code.co_names:
        obj = globals_.get(name)
        if name in RUNS_A_SCENARIO or getattr(obj, "__name__", None) in RUNS_A_SCENARIO:
            return True
        if callable(obj) and getattr(obj, "__module__", "").startswith(("test_", "conftest")):
            inner = getattr(obj, "__code__", None) or getattr(
                getattr(obj, "__init__", None), "__code__", None
            )
            inner_globals = getattr(obj, "__globals__", globals_)
            if inner is not None and _runs_a_scenario(inner, inner_globals, seen):
                return True
    return any(
        _runs_a_scenario(c, globals_, seen) for c in code.co_consts if hasattr(c, "co_names")
    )


def pytest_collection_modifyitems(items) -> None:
    """Mark ``slow`` every test that runs a scenario or the command line (see
    :data:`RUNS_A_SCENARIO`), through its own body or any fixture it takes."""
    for item in items:
        function = getattr(item, "function", None)
        if function is None:
            continue
        codes = [(function.__code__, function.__globals__)]
        info = getattr(item, "_fixtureinfo", None)
        for defs in info.name2fixturedefs.values() if info is not None else ():
            for fixture in defs:
                func = getattr(fixture.func, "__wrapped__", fixture.func)
                if hasattr(func, "__code__"):
                    codes.append((func.__code__, func.__globals__))
        seen: set = set()
        if any(_runs_a_scenario(code, globals_, seen) for code, globals_ in codes):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def urdf_text() -> str:
    return URDF.read_text()


@pytest.fixture
def robot() -> RobotModel:
    return RobotModel.load()


def run_scenario(name: str, duration: float, controllers: Sequence[Controller] | None = None):
    """The first ``duration`` s of scenario ``name`` in this process, on Harpy, its terrain
    and ground, from its initial state: ``(record, robot, controllers)``. ``controllers``
    replace the scenario's own (built from it by default)."""
    scenario = load_scenario(name)
    robot = RobotModel.load()
    controllers = scenario.build_controllers() if controllers is None else list(controllers)
    sim = Simulator(robot, controllers, scenario.terrain, scenario.ground, dt=scenario.dt)
    q0, v0 = scenario.initial.state(robot, scenario.ground, controllers)
    return sim.run(q0, v0, duration), robot, controllers


@pytest.fixture(scope="session")
def stand_scenario():
    return load_scenario("stand")


class ConstantController(Controller):
    """Applies fixed torques and thrust; counts its ticks (a test double)."""

    name = "test_constant"

    def __init__(self, torques=None, thrust=None, rate_hz=None) -> None:
        self.torques = None if torques is None else np.asarray(torques, dtype=float)
        self.thrust_value = None if thrust is None else np.asarray(thrust, dtype=float)
        self.rate_hz = rate_hz
        self.ticks = 0
        self.reset_calls = 0

    def reset(self, robot: RobotModel, observation: Observation) -> None:
        self.reset_calls += 1
        self.ticks = 0

    def step(self, observation: Observation) -> Command:
        self.ticks += 1
        return Command(self.torques, self.thrust_value, {"ticks": float(self.ticks)})


#: The title :func:`paper_outputs` gives its figure (``--title``; a figure has none unless
#: asked for).
PAPER_TITLE = "Fig. 5 of the paper run"


@pytest.fixture(scope="session")
def paper_outputs(tmp_path_factory) -> Path:
    """The main job's viewing outputs, once per session: ``harpy run paper --html
    paper.html --plot fig5.pdf --log paper.npz --title PAPER_TITLE`` in a fresh directory
    (returned)."""
    out = tmp_path_factory.mktemp("paper-outputs")
    res = run_harpy(
        "run", "paper", "--html", "paper.html", "--plot", "fig5.pdf", "--log", "paper.npz",
        "--title", PAPER_TITLE, "--no-progress", cwd=out,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    return out


@pytest.fixture(scope="module", params=["compiled", "python"])
def kernel_path(request):
    """Run the module's tests on both step kernels (sim/physics/step_kernel.py): the compiled one
    (skipped, with the reason, where it is not built) and the Python reference."""
    from sim.physics.kernels import KERNEL_ENV, STEP_KERNEL

    if request.param == "compiled" and STEP_KERNEL.error() is not None:
        pytest.skip(f"compiled kernel not built: {STEP_KERNEL.error()}")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(KERNEL_ENV, request.param)
        yield request.param
