"""MkDocs hooks: tables generated from the code, so that a page cannot fall behind it.

A page line ``<!-- fields: package.module.Class -->`` becomes a table of the dataclass's
fields: each one's name, its default (from the class itself) and its description (from the
``Attributes:`` section of its Google-style docstring). A field the docstring does not
describe fails the build, as does a name that does not import.
"""

from __future__ import annotations

import dataclasses
import importlib
import re
from typing import Any

from griffe import Docstring, DocstringSectionKind

FIELDS = re.compile(r"^<!-- fields: ([\w.]+) -->$", re.MULTILINE)


def _class(path: str) -> type:
    """The class a dotted path names."""
    module, _, name = path.rpartition(".")
    return getattr(importlib.import_module(module), name)


def _descriptions(cls: type) -> dict[str, str]:
    """Each attribute's description in the class docstring's ``Attributes:`` section."""
    parsed = Docstring(cls.__doc__ or "").parse("google")
    out: dict[str, str] = {}
    for section in parsed:
        if section.kind is DocstringSectionKind.attributes:
            for item in section.value:
                out[item.name] = " ".join(item.description.split())
    return out


def _default(f: dataclasses.Field) -> str:
    """A field's default as Python writes it (a factory's: what it makes)."""
    if f.default is not dataclasses.MISSING:
        value: Any = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        return "(required)"
    return f"`{value!r}`".replace("|", "\\|")


def fields_table(path: str) -> str:
    """The Markdown table of a dataclass's fields (see the module docstring)."""
    cls = _class(path)
    described = _descriptions(cls)
    missing = [f.name for f in dataclasses.fields(cls) if f.name not in described]
    if missing:
        raise ValueError(f"{path}: fields without a description in its docstring: {missing}")
    rows = ["| parameter | default | what |", "|---|---|---|"]
    for f in dataclasses.fields(cls):
        text = described[f.name].replace("|", "\\|")
        rows.append(f"| `{f.name}` | {_default(f)} | {text} |")
    return "\n".join(rows)


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    """Replace each ``<!-- fields: ... -->`` line by its table."""
    return FIELDS.sub(lambda m: fields_table(m.group(1)), markdown)
