"""Run every benchmark: ``python -m bench [--repeats N] [--json bench.json]``.

Prints each block's table and, with ``--json``, writes all figures in one file, keyed by
block, with the machine they ran on.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

from bench import (
    bench_dynamics,
    bench_erg,
    bench_mpc,
    bench_paper,
    bench_scenarios,
    bench_viz,
    bench_walking,
)
from bench.report import MACHINE, add_quick

BLOCKS = (
    ("dynamics and the stand loop", bench_dynamics),
    ("walking stack", bench_walking),
    ("reference governor", bench_erg),
    ("flight MPC", bench_mpc),
    ("the paper scenario", bench_paper),
    ("every scenario, the loop's tick and the start-up", bench_scenarios),
    ("replays", bench_viz),
)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="every benchmark, one table per block")
    parser.add_argument("--repeats", type=int, default=None, help="repeats per block")
    parser.add_argument("--json", default=None, help="write all figures to this file")
    add_quick(parser)
    args = parser.parse_args(argv)
    everything: dict[str, Any] = {"machine": MACHINE}
    with tempfile.TemporaryDirectory() as tmp:
        for title, module in BLOCKS:
            print(f"== {title} ==")
            name = module.__name__.split(".")[-1]
            out = Path(tmp) / f"{name}.json"
            extra = [] if args.repeats is None else ["--repeats", str(args.repeats)]
            extra += ["--quick"] if args.quick else []
            module.main([*extra, "--json", str(out)])
            everything[name] = json.loads(out.read_text(encoding="utf-8"))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(everything, fh, indent=2, default=str)
        print(f"figures: {args.json}")


if __name__ == "__main__":
    main()
