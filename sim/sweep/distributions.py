"""Distributions of a sweep's varied values: ``uniform(a,b)``, ``normal(mu,sigma)``,
``choice(a,b,...)``; and ``scaled(KEY,factor)``, a value tied to another varied key (its
drawn value times ``factor``: ``ground.mu_c=scaled(ground.mu_s,0.9)`` keeps the Coulomb
friction below the static one).

A distribution is written as text (on the command line, ``--vary KEY=DIST``, or in a sweep
file) and parsed once, before anything runs; a malformed one is a :class:`SweepError` that
names it. Draws come from a ``numpy.random.Generator`` the caller seeds, so a sample's
values depend only on its seed.
"""

from __future__ import annotations

import math
import re
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from harpy_control.exceptions import SweepError

__all__ = ["Choice", "Distribution", "Normal", "Scaled", "Uniform", "parse_distribution"]

_CALL = re.compile(r"^\s*([a-z_]+)\s*\((.*)\)\s*$", re.S)


class Distribution(ABC):
    """A distribution of one varied value."""

    text: str

    @abstractmethod
    def draw(self, rng: np.random.Generator) -> Any:
        """One value, from ``rng``."""

    @abstractmethod
    def values(self) -> tuple[Any, ...]:
        """Representative values (bounds, mean, choices): a sweep checks each fits its key."""


@dataclass(frozen=True)
class Uniform(Distribution):
    """Uniform on ``[low, high]``."""

    low: float
    high: float
    text: str = ""

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))

    def values(self) -> tuple[float, ...]:
        return (self.low, 0.5 * (self.low + self.high), self.high)


@dataclass(frozen=True)
class Normal(Distribution):
    """Normal with mean ``mu`` and standard deviation ``sigma``."""

    mu: float
    sigma: float
    text: str = ""

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.normal(self.mu, self.sigma))

    def values(self) -> tuple[float, ...]:
        return (self.mu - 3.0 * self.sigma, self.mu, self.mu + 3.0 * self.sigma)


@dataclass(frozen=True)
class Choice(Distribution):
    """One of ``options``, each equally likely (numbers, ``true``/``false`` or words)."""

    options: tuple[Any, ...]
    text: str = ""

    def draw(self, rng: np.random.Generator) -> Any:
        return self.options[int(rng.integers(len(self.options)))]

    def values(self) -> tuple[Any, ...]:
        return self.options


@dataclass(frozen=True)
class Scaled(Distribution):
    """Not drawn: the value of the varied key ``source`` times ``factor``."""

    source: str
    factor: float
    text: str = ""

    def draw(self, rng: np.random.Generator) -> Any:
        raise SweepError(f"'{self.text}' is derived from '{self.source}', not drawn")

    def values(self) -> tuple[Any, ...]:
        return ()


def _number(token: str, text: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise SweepError(f"distribution '{text}': {token.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise SweepError(f"distribution '{text}': {token.strip()!r} is not finite")
    return value


def _option(token: str, text: str) -> Any:
    token = token.strip().strip("'\"")
    if not token:
        raise SweepError(f"distribution '{text}': an empty choice")
    if token in ("true", "false"):
        return token == "true"
    try:
        value = int(token)
    except ValueError:
        pass
    else:
        return value
    try:
        number = float(token)
    except ValueError:
        return token
    if not math.isfinite(number):
        raise SweepError(f"distribution '{text}': {token!r} is not finite")
    return number


def parse_distribution(text: str) -> Distribution:
    """Parse ``uniform(a,b)`` (``a <= b``), ``normal(mu,sigma)`` (``sigma >= 0``),
    ``choice(a,b,...)`` or ``scaled(KEY,factor)``.

    Raises:
        SweepError: Unknown form, wrong number of arguments or a bad value, named.
    """
    if not isinstance(text, str):
        raise SweepError(f"distribution {text!r} must be text such as 'uniform(0.4,0.8)'")
    match = _CALL.match(text)
    forms = "uniform(a,b), normal(mu,sigma), choice(a,b,...), scaled(KEY,factor)"
    if match is None:
        raise SweepError(f"distribution '{text}' is not one of {forms}")
    name, inner = match.group(1), match.group(2)
    args = [a for a in inner.split(",")] if inner.strip() else []
    if name == "uniform":
        if len(args) != 2:
            raise SweepError(f"distribution '{text}': uniform takes 2 arguments (a,b)")
        low, high = (_number(a, text) for a in args)
        if low > high:
            raise SweepError(f"distribution '{text}': uniform needs a <= b")
        return Uniform(low, high, text.strip())
    if name == "normal":
        if len(args) != 2:
            raise SweepError(f"distribution '{text}': normal takes 2 arguments (mu,sigma)")
        mu, sigma = (_number(a, text) for a in args)
        if sigma < 0.0:
            raise SweepError(f"distribution '{text}': normal needs sigma >= 0")
        return Normal(mu, sigma, text.strip())
    if name == "choice":
        if not args:
            raise SweepError(f"distribution '{text}': choice needs at least one option")
        return Choice(tuple(_option(a, text) for a in args), text.strip())
    if name == "scaled":
        if len(args) != 2 or not args[0].strip():
            raise SweepError(f"distribution '{text}': scaled takes 2 arguments (KEY,factor)")
        return Scaled(args[0].strip(), _number(args[1], text), text.strip())
    raise SweepError(f"distribution '{text}': unknown '{name}'; available: {forms}")
