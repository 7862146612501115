"""A controller whose parameters are one dataclass, taken as keyword arguments.

The registry and the supervisor read a controller's keywords from its signature
(``inspect.signature``: unknown names are refused, counts annotated ``int`` must be whole
numbers). A controller that takes ``**params`` and builds its parameters' dataclass from
them gives that signature from the dataclass's fields (:func:`keyword_signature`) and
refuses an unknown keyword as Python would (:func:`parameters_from_keywords`).
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping
from typing import Any, TypeVar

__all__ = ["BACKEND", "keyword_signature", "parameters_from_keywords"]

BACKEND = inspect.Parameter(
    "backend", inspect.Parameter.KEYWORD_ONLY, default=None, annotation="str | None"
)
"""The ``backend`` keyword of a controller that holds compiled twins
(:mod:`harpy_control.backend`): not one of its parameters."""

P = TypeVar("P")


def keyword_signature(params_type: type, *extra: inspect.Parameter) -> inspect.Signature:
    """The keyword-only signature of a constructor that takes the fields of the dataclass
    ``params_type`` (their defaults and annotations), then ``extra``."""
    keyword = inspect.Parameter.KEYWORD_ONLY
    fields = [
        inspect.Parameter(f.name, keyword, default=f.default, annotation=f.type)
        for f in dataclasses.fields(params_type)
    ]
    return inspect.Signature([*fields, *extra], return_annotation="None")


def parameters_from_keywords(owner: str, params_type: type[P], keywords: Mapping[str, Any]) -> P:
    """``params_type(**keywords)``, an unknown keyword refused with the message of a
    constructor that spells its keywords out.

    Raises:
        TypeError: A keyword that is no field of ``params_type``.
    """
    names = {f.name for f in dataclasses.fields(params_type)}
    for key in keywords:
        if key not in names:
            raise TypeError(f"{owner}.__init__() got an unexpected keyword argument '{key}'")
    return params_type(**keywords)
