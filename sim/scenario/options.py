"""The options of ``harpy run`` that reshape a scenario or name outputs, checked up front.

* ``--controller SPEC``: the run's controllers instead of the scenario's; a controller the
  scenario also names keeps the scenario's parameters for it.
* ``--param NAME.KEY=VALUE``: one parameter of the run's controller ``NAME`` (its spec or
  its registered name), or of the controller a supervisor builds under that name
  (``walking``, ``jump``: :data:`~harpy_control.control.tuning.NESTED`); ``VALUE`` is read as
  a TOML value (``3``, ``0.5``, ``true``, ``[1, 2]``, ``"text"``), or else taken as a plain
  string. A table value is merged key by key into the parameter's table
  (``--param jump.mpc={solver="clarabel"}`` keeps the MPC's other options), anything else
  replaces it; ``--param`` goes over everything else (the robot's file, the scenario).
* Output paths (``--log``, ``--metrics``, ``--html``, ``--plot``) are checked before the
  simulation: the directory exists and is writable, the path is not a directory, and a
  plot's suffix is one :func:`viz.figures.plots.save_plot` can write.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from harpy_control.control.registry import resolve_controller
from harpy_control.control.tuning import NESTED, merged
from harpy_control.exceptions import HarpyError, ScenarioError
from sim.scenario.loader import ControllerSpec, Scenario

__all__ = ["parse_param", "select_controllers", "check_output_path"]


def parse_param(text: str) -> tuple[str, str, Any]:
    """``"NAME.KEY=VALUE"`` -> ``(NAME, KEY, value)``.

    Raises:
        HarpyError: The text is not of that form.
    """
    target, sep, value_text = text.partition("=")
    name, dot, key = target.rpartition(".")
    if not sep or not dot or not name or not key.isidentifier():
        raise HarpyError(f"--param {text!r} must be NAME.KEY=VALUE (e.g. walking.steps=4)")
    try:
        value = tomllib.loads(f"v = {value_text}")["v"]
    except tomllib.TOMLDecodeError:
        value = value_text
    return name, key, value


def _names(spec: ControllerSpec) -> set[str]:
    """What ``--param`` may call a controller: its spec and its registered name."""
    cls = _class_of(spec.spec)
    return {spec.spec} | ({cls.name} if cls is not None and cls.name else set())


def _nested(spec: ControllerSpec) -> tuple[str, ...]:
    """The sub-controllers' names ``spec``'s controller builds from its parameters."""
    name = getattr(_class_of(spec.spec), "name", None)
    return NESTED.get(name, ()) if isinstance(name, str) else ()


def _class_of(spec: str) -> type | None:
    try:
        return resolve_controller(spec)
    except HarpyError:
        return None


def _scenario_params(scenario: Scenario, spec: str) -> dict[str, Any]:
    """The scenario's parameters for the controller ``spec`` names (by the same spec, or
    else by the same class), or none."""
    for c in scenario.controllers:
        if c.spec == spec:
            return dict(c.params)
    cls = _class_of(spec)
    for c in scenario.controllers:
        if cls is not None and _class_of(c.spec) is cls:
            return dict(c.params)
    return {}


def select_controllers(
    scenario: Scenario, specs: Sequence[str] | None, params: Sequence[str] | None
) -> Scenario:
    """The scenario with ``--controller`` and ``--param`` applied.

    Raises:
        HarpyError: A ``--param`` names no controller of the run.
    """
    controllers = list(scenario.controllers)
    if specs:
        controllers = [ControllerSpec(s, _scenario_params(scenario, s)) for s in specs]
    for text in params or ():
        name, key, value = parse_param(text)
        found = False
        for i, c in enumerate(controllers):
            if name in _names(c):
                controllers[i] = ControllerSpec(c.spec, merged(c.params, {key: value}))
                found = True
            elif name in _nested(c):
                sub = c.params.get(name, {})
                sub = merged(sub if isinstance(sub, dict) else {}, {key: value})
                controllers[i] = ControllerSpec(c.spec, {**c.params, name: sub})
                found = True
        if not found:
            known = sorted(set().union(*(_names(c) | set(_nested(c)) for c in controllers)))
            raise ScenarioError(
                f"--param {text!r}: the run has no controller '{name}'; it has {known}"
            )
    if not specs and not params:
        return scenario
    raw = dict(scenario.raw)
    raw["controllers"] = [{"spec": c.spec, "params": dict(c.params)} for c in controllers]
    return replace(scenario, controllers=tuple(controllers), raw=raw)


def check_output_path(path: Path | None, what: str) -> None:
    """Refuse, before any work, an output that cannot be written.

    Raises:
        HarpyError: The directory is missing or not writable, the path is a directory, or
            a plot's suffix is unknown.
    """
    if path is None:
        return
    directory = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise HarpyError(f"cannot write {what} '{path}': it is a directory")
    if not directory.is_dir():
        raise HarpyError(f"cannot write {what} '{path}': no directory '{directory}'")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise HarpyError(f"cannot write {what} '{path}': directory '{directory}' is not writable")
    if what == "plot":
        from viz.figures.plots import plot_format  # matplotlib is not loaded by this

        plot_format(path)
