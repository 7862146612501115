"""What every benchmark shares: timing a call, the command line, printing and JSON."""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

__all__ = [
    "MACHINE", "machine_speed_ms", "per_call_samples", "per_call_us", "parse_args", "emit",
    "require_ok",
]  # fmt: skip

MACHINE = f"{platform.machine()} {platform.processor() or ''} python {platform.python_version()}"


def machine_speed_ms() -> float:
    """The machine's speed now, for reading the figures beside it: ``sum(range(10**6))`` in
    Python, best of five [ms] (about 13 ms on this project's 2-core VM in a quiet hour; the
    same VM gives 20 or more in a busy one, and every figure moves with it)."""
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        sum(range(10**6))
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def per_call_samples(fn: Callable[[], object], calls: int, repeats: int) -> list[float]:
    """Mean time of one call [us], once per repeat."""
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls * 1e6)
    return samples


def per_call_us(fn: Callable[[], object], calls: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean time of one call [us]."""
    return statistics.median(per_call_samples(fn, calls, repeats))


def parse_args(doc: str | None, argv: list[str] | None, repeats: int) -> argparse.Namespace:
    """``--repeats N``, ``--json F`` and ``--quick`` for a benchmark module with docstring
    ``doc``."""
    parser = argparse.ArgumentParser(description=(doc or "").splitlines()[0])
    parser.add_argument("--repeats", type=int, default=repeats)
    parser.add_argument("--json", default=None, help="also write the figures as JSON")
    add_quick(parser)
    return parser.parse_args(argv)


def add_quick(parser: argparse.ArgumentParser) -> None:
    """The ``--quick`` flag: every figure from the least work (a smoke test of the bench)."""
    parser.add_argument(
        "--quick",
        action="store_true",
        help="the least work per figure: checks that the bench runs; its figures mean nothing",
    )


def require_ok(record: Any, what: str) -> None:
    """Stop the bench when a run it times did not end ``ok`` (a fall or a divergence is
    not the speed of the loop).

    Raises:
        SystemExit: With one line naming the run and how it ended.
    """
    if record.status != "ok":
        raise SystemExit(
            f"bench: {what} ended '{record.status}' ({record.message}); its timing means nothing"
        )


def emit(rows: Sequence[tuple[str, str]], res: dict[str, Any], json_path: str | None) -> None:
    """Print ``(label, value)`` rows and the machine; write ``res`` as JSON if asked."""
    speed = machine_speed_ms()
    for name, value in rows:
        print(f"{name:<42} {value:>14}")
    print(f"machine: {MACHINE}; sum(range(10**6)) in {speed:.1f} ms now (best of 5)")
    if json_path:
        with open(json_path, "w", encoding="utf-8") as fh:
            json.dump({**res, "machine": MACHINE, "machine_speed_ms": speed}, fh, indent=2)
