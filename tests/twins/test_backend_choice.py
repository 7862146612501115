"""The ``backend`` argument (harpy_control/backend.py): every class that holds a compiled
twin chooses it itself and hands it down (the supervisor to its walks and jumps, the walk
to its IK and ERG, the jump to its flight MPC); the environment variables set the default
only."""

from __future__ import annotations

import pytest
from conftest import run_scenario

from harpy_control import make_controller
from harpy_control.backend import twins
from sim.scenario.loader import load_scenario

ENVS = ("HARPY_KERNEL", "HARPY_IK", "HARPY_ERG", "HARPY_MPC")
pytestmark = pytest.mark.skipif(
    any(t.error() is not None for t in twins()), reason="a compiled twin is not built here"
)


def _built(scenario: str, backend: str) -> list:
    """The scenario's controllers, each given ``backend``."""
    return [
        make_controller(c.spec, {**c.params, "backend": backend})
        if c.spec in ("supervisor", "walking", "jump")
        else c.build()
        for c in load_scenario(scenario).controllers
    ]


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_the_supervisor_hands_its_backend_to_its_walks(backend: str, monkeypatch) -> None:
    other = "compiled" if backend == "python" else "python"
    for env in ENVS:
        monkeypatch.setenv(env, other)  # the default says the other: the argument wins
    _, _, controllers = run_scenario("paper", 0.02, _built("paper", backend))
    walk = controllers[0].active
    assert type(walk).__name__ == "WalkingController" and walk.backend == backend
    assert walk.ik.compiled == (backend == "compiled")
    assert walk.erg.compiled == (backend == "compiled")


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_the_jump_hands_its_backend_to_its_mpc(backend: str, monkeypatch) -> None:
    other = "compiled" if backend == "python" else "python"
    monkeypatch.setenv("HARPY_MPC", other)
    jump = make_controller("jump", {"backend": backend})
    run_scenario("jump", 0.02, [jump])
    assert jump.backend == backend
    assert jump.flight.mpc.compiled == (backend == "compiled")


@pytest.mark.parametrize("name", ["walking", "jump", "supervisor"])
def test_a_bad_backend_is_refused_when_the_controller_is_made(name: str) -> None:
    expected = "backend = 'gpu': expected 'python', 'compiled' or 'auto'"
    params = {"schedule": [{"mode": "stand", "cycles": 1}]} if name == "supervisor" else {}
    with pytest.raises(Exception, match=expected):
        make_controller(name, {**params, "backend": "gpu"})


def test_a_twin_asked_for_auto_says_when_it_falls_back_whatever_the_default(
    monkeypatch, capsys
) -> None:
    """``backend="auto"`` where the environment's default is ``python`` and the twin does
    not load: the Python runs, and the one notice names that twin."""
    from harpy_control import backend
    from harpy_control.erg.governor import ERG, ExplicitReferenceGovernor

    monkeypatch.setattr(ERG, "_tried", True)  # as if it had failed to load
    monkeypatch.setattr(ERG, "_module", None)
    monkeypatch.setattr(ERG, "_error", "not built")
    monkeypatch.setenv("HARPY_ERG", "python")
    monkeypatch.setattr(backend, "_TOLD", set())
    assert not ExplicitReferenceGovernor(1, backend="auto").compiled
    notice = capsys.readouterr().err.splitlines()
    assert len(notice) == 1 and "compiled ERG update unavailable (not built)" in notice[0]
