"""Finding controllers: by registered name, entry point, ``module:Class`` or ``path.py:Class``.

Third-party packages register controllers under the entry point group
``harpy_control.controllers``::

    [project.entry-points."harpy_control.controllers"]
    my_gait = "my_package.gait:MyGait"
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import numbers
import sys
from collections.abc import Callable, Mapping
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, TypeVar

from harpy_control.control.contract import Controller
from harpy_control.exceptions import ControllerNotFound, ScenarioError

__all__ = [
    "ENTRY_POINT_GROUP",
    "register_controller",
    "available_controllers",
    "resolve_controller",
    "make_controller",
]

ENTRY_POINT_GROUP = "harpy_control.controllers"
_REGISTRY: dict[str, type[Controller]] = {}
C = TypeVar("C", bound=type[Controller])


def register_controller(cls: C) -> C:
    """Class decorator: register a controller under its ``name``."""
    if not cls.name:
        raise ValueError(f"{cls.__qualname__} has no 'name' to register under")
    _REGISTRY[cls.name] = cls
    return cls


def available_controllers() -> dict[str, type[Controller]]:
    """Registered and entry-point controllers, by name. The built-in controllers register
    themselves as their modules are imported, which ``import harpy_control`` does (and so
    every import of a module of the package, its parent first)."""
    found = dict(_REGISTRY)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name not in found:
            try:
                found[ep.name] = ep.load()
            except Exception:  # a broken plug-in must not hide the others
                continue
    return found


def _load_from_file(path: Path, attr: str) -> Any:
    if not path.is_file():
        raise ControllerNotFound(f"controller file '{path}' does not exist")
    module_name = f"harpy_user_{path.stem}_{abs(hash(path.resolve()))}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    if spec is None or spec.loader is None:
        raise ControllerNotFound(f"cannot import '{path}' as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        raise ControllerNotFound(f"importing '{path}' failed: {exc}") from exc
    if not hasattr(module, attr):
        raise ControllerNotFound(f"'{path}' defines no '{attr}'")
    return getattr(module, attr)


def resolve_controller(spec: str) -> type[Controller]:
    """The controller class a spec names.

    Args:
        spec: A registered name, an entry-point name, ``package.module:Class`` or
            ``path/to/file.py:Class``.

    Raises:
        ControllerNotFound: Nothing matches; the message lists the available names.
    """
    if ":" in spec:
        target, attr = spec.rsplit(":", 1)
        if target.endswith(".py"):
            obj = _load_from_file(Path(target), attr)
        else:
            try:
                module = importlib.import_module(target)
            except ImportError as exc:
                raise ControllerNotFound(f"cannot import module '{target}': {exc}") from exc
            if not hasattr(module, attr):
                raise ControllerNotFound(f"module '{target}' defines no '{attr}'")
            obj = getattr(module, attr)
    else:
        found = available_controllers()
        if spec not in found:
            raise ControllerNotFound(
                f"no controller named '{spec}'; available: {sorted(found)}; or give "
                "'module:Class' or 'file.py:Class'"
            )
        obj = found[spec]
    if not (inspect.isclass(obj) and issubclass(obj, Controller)):
        raise ControllerNotFound(f"'{spec}' is not a harpy_control.Controller subclass")
    return obj


def _check_integers(spec: str, cls: type[Controller], params: Mapping[str, Any]) -> None:
    """Parameters annotated ``int`` (counts: steps, iterations) take whole numbers >= 0."""
    for name, par in inspect.signature(cls).parameters.items():
        if name not in params or par.annotation not in (int, "int"):
            continue
        value = params[name]
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
            raise ScenarioError(
                f"controller '{spec}': parameter {name} = {value!r} must be a whole number >= 0"
            )


def make_controller(spec: str, params: Mapping[str, Any] | None = None) -> Controller:
    """Instantiate a controller from a spec and keyword parameters.

    Raises:
        ControllerNotFound: See :func:`resolve_controller`; or the class does not implement
            the contract (an abstract method such as ``step`` is missing).
        ScenarioError: The parameters do not fit the controller's constructor (the unknown
            names and the accepted ones), an integer parameter is not a whole number >= 0,
            or the constructor rejects their values (its ``ValueError`` or ``TypeError``,
            with the controller named).
    """
    cls = resolve_controller(spec)
    if inspect.isabstract(cls):
        missing = sorted(getattr(cls, "__abstractmethods__", ()))
        raise ControllerNotFound(
            f"controller '{spec}' ({cls.__qualname__}) does not implement {', '.join(missing)}"
            " (a Controller needs reset() and step())"
        )
    params = dict(params or {})
    factory: Callable[..., Controller] = cls
    signature = inspect.signature(cls)
    try:
        signature.bind(**params)
    except TypeError as exc:
        takes_any = any(p.kind is p.VAR_KEYWORD for p in signature.parameters.values())
        accepted = [
            n
            for n, p in signature.parameters.items()
            if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
        ]
        unknown = sorted(set(params) - set(accepted)) if not takes_any else []
        if unknown:
            raise ScenarioError(
                f"controller '{spec}': unknown parameter(s) {unknown}; accepted: {accepted}"
            ) from exc
        raise ScenarioError(f"controller '{spec}': {exc}") from exc
    _check_integers(spec, cls, params)
    try:
        return factory(**params)
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"controller '{spec}': {exc}") from exc
