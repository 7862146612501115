"""A sweep's outputs: ``results.csv``, ``summary.json`` and a plot per varied key.

Everything here is computed from the sweep's rows (the results of
:func:`sim.sweep.sample.run_sample`), sorted by sample, so the files are the same whatever
order the samples finished in.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from harpy_control.exceptions import SweepError
from harpy_control.io.atomic_file import write_atomic

__all__ = ["wilson_interval", "write_results_csv", "summarize", "write_summary", "plot_success"]

_Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def wilson_interval(successes: int, n: int, z: float = _Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % by default).

    ``(p + z^2/2n -+ z sqrt(p (1 - p)/n + z^2/4n^2)) / (1 + z^2/n)`` with ``p = k/n``;
    ``(0, 1)`` for ``n = 0``.
    """
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    center = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n))
    return max(0.0, center - half), min(1.0, center + half)


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # the shortest text that reads back to the same float
    return str(value)


def table_columns(rows: Sequence[dict[str, Any]], keys: Sequence[str]) -> list[str]:
    """The CSV's columns: ``sample``, ``seed``, each varied key, ``status``, ``cause``,
    ``message``, then every metric in the order the rows (by sample) first name it."""
    metrics: dict[str, None] = {}
    for row in rows:
        for name in row["metrics"]:
            metrics.setdefault(name, None)
    return ["sample", "seed", *keys, "status", "cause", "message", *metrics]


def write_results_csv(path: Path, rows: Sequence[dict[str, Any]], keys: Sequence[str]) -> Path:
    """Write one line per row (sorted by sample), atomically."""
    rows = sorted(rows, key=lambda r: r["sample"])
    columns = table_columns(rows, keys)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        cells = {
            "sample": row["sample"],
            "seed": row["seed"],
            "status": row["status"],
            "cause": row.get("cause") or "",
            "message": row.get("message", ""),
            **{k: row["values"].get(k) for k in keys},
            **row["metrics"],
        }
        writer.writerow([_cell(cells.get(c)) for c in columns])
    text = buf.getvalue().encode("utf-8")
    return write_atomic(path, lambda fh: fh.write(text), "results", SweepError)


def summarize(
    rows: Sequence[dict[str, Any]], requested: int, header: dict[str, Any]
) -> dict[str, Any]:
    """``samples``, ``success_rate``, ``ci95`` (Wilson), ``failures`` by cause, and the
    sweep's own facts (``header``). A sample succeeds when its run ends ``ok``: no fall,
    no obstacle contact, no slip, the governor's rows held (a ``degraded`` sample has a
    cause, :func:`sim.sweep.sample.failure_cause`)."""
    n = len(rows)
    causes = Counter(str(r["cause"]) for r in rows if r.get("cause"))
    ok = n - sum(causes.values())
    low, high = wilson_interval(ok, n)
    return {
        **header,
        "requested_samples": requested,
        "samples": n,
        "complete": n >= requested,
        "successes": ok,
        "success_rate": ok / n if n else None,
        "ci95": [low, high],
        "failures": dict(sorted(causes.items())),
        "failed_samples": sorted(r["sample"] for r in rows if r.get("cause")),
    }


def write_summary(path: Path, summary: dict[str, Any]) -> Path:
    """Write the summary as JSON, atomically."""
    text = (json.dumps(summary, indent=2, sort_keys=True) + "\n").encode("utf-8")
    return write_atomic(path, lambda fh: fh.write(text), "summary", SweepError)


def _file_name(key: str) -> str:
    return "success_vs_" + re.sub(r"[^A-Za-z0-9]+", "_", key).strip("_") + ".png"


def plot_success(out: Path, rows: Sequence[dict[str, Any]], keys: Sequence[str]) -> list[Path]:
    """One figure per varied key: each sample's outcome (1 success, 0 failure) against its
    value, and the success rate with its Wilson interval in bins of the value (per option for
    a key of a few values). Needs matplotlib (the ``plot`` extra)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    paths = []
    rows = sorted(rows, key=lambda r: r["sample"])
    for key in keys:
        pairs = [(r["values"].get(key), not r.get("cause")) for r in rows]
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v, _ in pairs)
        fig, ax = plt.subplots(figsize=(6.0, 3.6))
        labels = sorted({str(v) for v, _ in pairs})
        if numeric and len(labels) > 8:
            x = np.array([float(v) for v, _ in pairs])
            y = np.array([float(s) for _, s in pairs])
            ax.plot(x, y, "|", color="0.4", markersize=12, label="sample (1 = success)")
            edges = np.unique(np.quantile(x, np.linspace(0.0, 1.0, min(9, len(x) // 10 + 2))))
            centers, rates, lows, highs = [], [], [], []
            for a, b in zip(edges[:-1], edges[1:], strict=True):
                inside = (x >= a) & ((x < b) | (b == edges[-1]))
                n = int(inside.sum())
                if n:
                    k = int(y[inside].sum())
                    lo, hi = wilson_interval(k, n)
                    centers.append(0.5 * (a + b))
                    rates.append(k / n)
                    lows.append(max(0.0, k / n - lo))  # >= 0 also where rounding says not
                    highs.append(max(0.0, hi - k / n))
            ax.errorbar(
                centers, rates, yerr=[lows, highs], fmt="o-", color="C0", capsize=3,
                label="success rate, 95 % Wilson",
            )  # fmt: skip
        else:
            for i, label in enumerate(labels):
                group = [s for v, s in pairs if str(v) == label]
                k, n = sum(group), len(group)
                lo, hi = wilson_interval(k, n)
                err = [[max(0.0, k / n - lo)], [max(0.0, hi - k / n)]]
                ax.errorbar([i], [k / n], yerr=err, fmt="o", color="C0")
            ax.set_xticks(range(len(labels)), labels)
        ax.set_xlabel(key)
        ax.set_ylabel("success")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(True, alpha=0.3)
        if numeric and len(labels) > 8:  # under the axes, clear of the samples' ticks
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, fontsize=8,
                      frameon=False)  # fmt: skip
        fig.tight_layout()
        path = out / _file_name(key)
        write_atomic(path, lambda fh, fig=fig: fig.savefig(fh, format="png", dpi=100), "plot")
        plt.close(fig)
        paths.append(path)
    return paths
