"""A controller's parameters as a user reads them: each name, its default, its unit and what
it means, from the code itself (``harpy params NAME``).

The names and defaults are the constructor's signature (for a controller that takes one
dataclass's fields, :func:`~harpy_control.control.keywords.keyword_signature`, the
dataclass's fields); the meaning and the unit are the Google-style docstrings'
``Args:``/``Attributes:`` entries of the class, its ``__init__`` and its parameters'
dataclass (``params_type``), where a unit is written in brackets: ``Gait cycle [s].``
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from dataclasses import dataclass
from typing import Any

from harpy_control.control.contract import Controller

__all__ = ["ParameterDoc", "controller_parameters", "docstring_entries", "units_in"]

_SECTIONS = ("Args:", "Arguments:", "Attributes:", "Parameters:")
_ENTRY = re.compile(r"^(\*{0,2}[A-Za-z_][A-Za-z0-9_]*)\s*(?:\([^)]*\))?:\s*(.*)$")
_BRACKETS = re.compile(r"\[([^\[\]`]{1,24})\]")
_UNIT = re.compile(r"^(?:1/)?[A-Za-z°%µ\-][A-Za-z0-9°%µ/^.*\- ]*$|^-$")


@dataclass(frozen=True)
class ParameterDoc:
    """One parameter of a controller.

    Attributes:
        name: The keyword (as in a scenario's ``[controllers.params]`` or ``--param``).
        default: Its default in the code (``inspect.Parameter.empty``: required).
        unit: Its unit as the docstring brackets it (``"s"``, ``"N m/rad"``), ``"-"``
            for a number without one, ``""`` where the docstring gives none.
        doc: The docstring's description, in one line (``""`` if undocumented).
    """

    name: str
    default: Any
    unit: str
    doc: str


def docstring_entries(doc: str | None) -> dict[str, str]:
    """The ``name: description`` entries of a Google-style docstring's ``Args:`` and
    ``Attributes:`` sections, each description joined into one line."""
    out: dict[str, str] = {}
    lines = inspect.cleandoc(doc or "").splitlines()
    section_indent: int | None = None
    entry_indent: int | None = None
    current: str | None = None
    for line in lines:
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if stripped in _SECTIONS:
            section_indent, entry_indent, current = indent, None, None
            continue
        if section_indent is None:
            continue
        if stripped and indent <= section_indent:  # the section ended
            section_indent = current = None
            continue
        if not stripped:
            continue
        match = _ENTRY.match(stripped)
        if match and (entry_indent is None or indent == entry_indent):
            entry_indent = indent
            current = match.group(1).lstrip("*")
            out[current] = match.group(2).strip()
        elif current is not None:
            out[current] = f"{out[current]} {stripped}".strip()
    return out


def units_in(text: str) -> str:
    """The units a description brackets (``"Gait cycle [s]."`` -> ``"s"``), distinct and
    joined by ``", "``; ranges such as ``[0, 0.5]`` are not units."""
    found: list[str] = []
    for inner in _BRACKETS.findall(text):
        inner = inner.strip()
        if "," not in inner and _UNIT.match(inner) and inner not in found:
            found.append(inner)
    return ", ".join(found)


def _documented(cls: type) -> dict[str, str]:
    """Every ``Args:``/``Attributes:`` entry of the class, its ``__init__`` and its
    ``params_type`` dataclass; the dataclass's and the ``__init__``'s win over the
    class's own (which may describe attributes, not keywords)."""
    entries = docstring_entries(cls.__doc__)
    entries.update(docstring_entries(vars(cls).get("__init__", object).__doc__))
    params_type = getattr(cls, "params_type", None)
    if params_type is not None:
        entries.update(docstring_entries(params_type.__doc__))
    return entries


def controller_parameters(cls: type[Controller]) -> list[ParameterDoc]:
    """The parameters of a controller class, in its signature's order (not ``backend``,
    which chooses a compiled twin, and not ``*args``/``**kwargs``)."""
    entries = _documented(cls)
    params_type = getattr(cls, "params_type", None)
    defaults: dict[str, Any] = {}
    if params_type is not None and dataclasses.is_dataclass(params_type):
        for f in dataclasses.fields(params_type):
            if f.default is not dataclasses.MISSING:
                defaults[f.name] = f.default
            elif f.default_factory is not dataclasses.MISSING:
                defaults[f.name] = f.default_factory()
    out = []
    for name, par in inspect.signature(cls).parameters.items():
        if name == "backend" or par.kind in (par.VAR_POSITIONAL, par.VAR_KEYWORD):
            continue
        doc = entries.get(name, "")
        out.append(ParameterDoc(name, defaults.get(name, par.default), units_in(doc), doc))
    return out
