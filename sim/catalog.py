"""What exists, listed from the code: ``harpy list controllers|scenarios|robots`` and
``harpy params NAME``.

Each function gives rows of text (the command line aligns them): the registered
controllers with their classes (:func:`~harpy_control.control.registry.available_controllers`,
entry points included), the built-in scenarios with the first sentence of their files'
opening comment, the named robots with where their URDF and tuning come from, and a
controller's parameters with their defaults and units
(:func:`~harpy_control.control.parameter_docs.controller_parameters`).
"""

from __future__ import annotations

import inspect
import math
import re
from typing import Any

from harpy_control.control.parameter_docs import controller_parameters
from harpy_control.control.registry import available_controllers, resolve_controller
from harpy_control.control.tuning import robot_params
from harpy_control.robot.library import ROBOTS, available_robots
from sim.scenario.loader import SCENARIO_DIR, builtin_scenario_names

__all__ = ["LISTS", "controller_rows", "parameter_rows", "robot_rows", "scenario_rows"]

_WIDTH = 96  # a description is cut to fit a line of about 100 columns


_SENTENCE_END = re.compile(r"(?<!\bFig)(?<!\bEq)(?<!\be\.g)(?<!\bi\.e)\.\s+(?=[A-Z(`])")


def _first_sentence(text: str) -> str:
    text = " ".join(text.split())
    end = _SENTENCE_END.search(text)
    sentence = text if end is None else text[: end.start() + 1]
    return sentence if len(sentence) <= _WIDTH else sentence[: _WIDTH - 3].rstrip() + "..."


def controller_rows() -> list[tuple[str, ...]]:
    """``(name, module:Class, summary)`` of every controller found by name."""
    rows: list[tuple[str, ...]] = []
    for name, cls in sorted(available_controllers().items()):
        doc = inspect.getdoc(cls) or ""
        rows.append((name, f"{cls.__module__}:{cls.__qualname__}", _first_sentence(doc)))
    return rows


def _opening_comment(text: str) -> str:
    lines = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    return " ".join(lines)


def scenario_rows() -> list[tuple[str, ...]]:
    """``(name, summary)`` of every built-in scenario (``sim/scenario/builtin``)."""
    rows: list[tuple[str, ...]] = []
    for name in builtin_scenario_names():
        text = (SCENARIO_DIR / f"{name}.toml").read_text(encoding="utf-8")
        rows.append((name, _first_sentence(_opening_comment(text))))
    return rows


def robot_rows() -> list[tuple[str, ...]]:
    """``(name, URDF, tuning file)`` of every named robot (``--robot NAME``)."""
    rows: list[tuple[str, ...]] = []
    for name in available_robots():
        entry = ROBOTS[name]
        urdf = f"example-robot-data: {entry.urdf}" if entry.erd else entry.urdf
        rows.append((name, urdf, entry.params_file or "-"))
    return rows


LISTS = {"controllers": controller_rows, "scenarios": scenario_rows, "robots": robot_rows}
"""What ``harpy list WHAT`` lists, by ``WHAT``."""


def _shown(value: Any) -> str:
    if value is inspect.Parameter.empty:
        return "(required)"
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def parameter_rows(spec: str, robot: str | None = None) -> list[tuple[str, ...]]:
    """``(name, default, unit, description)`` of each parameter of the controller ``spec``
    (a registered name, ``module:Class`` or ``file.py:Class``); with ``robot``, the
    default is the robot's tuned value where its file sets one (marked ``*``).

    Raises:
        ControllerNotFound: No controller is called so (the message lists the names).
        RobotDescriptionError: An unknown robot.
    """
    cls = resolve_controller(spec)
    tuned = robot_params(robot).params.get(spec, {}) if robot is not None else {}
    rows: list[tuple[str, ...]] = []
    for p in controller_parameters(cls):
        default = _shown(tuned[p.name]) + " *" if p.name in tuned else _shown(p.default)
        rows.append((p.name, default, p.unit or "-", p.doc or "(undocumented)"))
    return rows
