"""Time ``harpy sweep`` on 1 and on 2 local workers, and check their tables agree.

    python -m bench.bench_sweep [--scenario walk] [--samples 8] [--repeats 1] [--json F]

Each repeat runs, as a user would, the whole command (the local cluster's start and
teardown included) into a fresh folder:

    harpy sweep walk --samples 8 --seed 1 --vary ground.mu_s=uniform(0.4,0.8) --out DIR
                     --workers W --no-progress

for W = 1 and W = 2, in alternation, and reports the wall time of each (median over
repeats), the speed-up, whether the two ``results.csv`` are byte-identical, the machine's
load average before and after (the machine may be shared: the figure depends on it), and
the time, and how many samples ran at once on average (the samples' own run times over the
command's wall time): near 2 on 2 workers means Dask keeps both busy, and a speed-up below it
that each sample ran slower, on cores shared with other jobs. A speed-up near 2 needs two
idle cores.
"""

from __future__ import annotations

import argparse
import filecmp
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.report import emit

ROOT = Path(__file__).resolve().parent.parent


def sample_seconds(out: Path) -> float:
    """The samples' own run times [s], summed (from the sweep's journal)."""
    rows = [json.loads(line) for line in (out / "rows.jsonl").read_text().splitlines()]
    return float(sum(r["timing"].get("wall_s") or 0.0 for r in rows))


def sweep_once(scenario: str, samples: int, workers: int, out: Path) -> float:
    """Wall time [s] of one ``harpy sweep`` command."""
    cmd = [
        sys.executable, "-m", "sim.cli", "sweep", scenario, "--samples", str(samples),
        "--seed", "1", "--vary", "ground.mu_s=uniform(0.4,0.8)", "--out", str(out),
        "--workers", str(workers), "--no-progress",
    ]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def run(scenario: str = "walk", samples: int = 8, repeats: int = 1) -> dict[str, Any]:
    load_before = os.getloadavg()
    started = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    times: dict[int, list[float]] = {1: [], 2: []}
    busy: dict[int, list[float]] = {1: [], 2: []}  # samples' run time / command's wall time
    identical = True
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats):
            for w in (1, 2):
                out = Path(tmp) / f"r{r}w{w}"
                times[w].append(sweep_once(scenario, samples, w, out))
                busy[w].append(sample_seconds(out) / times[w][-1])
            identical &= filecmp.cmp(
                Path(tmp) / f"r{r}w1" / "results.csv",
                Path(tmp) / f"r{r}w2" / "results.csv",
                shallow=False,
            )
    one, two = statistics.median(times[1]), statistics.median(times[2])
    return {
        "scenario": scenario,
        "samples": samples,
        "started": started,
        "cores": os.cpu_count(),
        "load_before": load_before,
        "load_after": os.getloadavg(),
        "wall_s_1_worker": one,
        "wall_s_2_workers": two,
        "all_1_worker": times[1],
        "all_2_workers": times[2],
        "speedup": one / two,
        "concurrency_1_worker": statistics.median(busy[1]),
        "concurrency_2_workers": statistics.median(busy[2]),
        "identical_results": identical,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="walk")
    parser.add_argument("--samples", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--json", default=None, help="also write the figures as JSON")
    args = parser.parse_args(argv)
    res = run(args.scenario, args.samples, args.repeats)
    load = "/".join(f"{x:.1f}" for x in res["load_before"])
    rows = [
        (f"sweep {res['scenario']}, {res['samples']} samples", res["started"]),
        ("1 worker (whole command)", f"{res['wall_s_1_worker']:.1f} s"),
        ("2 workers (whole command)", f"{res['wall_s_2_workers']:.1f} s"),
        ("speed-up", f"{res['speedup']:.2f}x"),
        (
            "samples running at once, 1 / 2 workers",
            f"{res['concurrency_1_worker']:.2f} / {res['concurrency_2_workers']:.2f}",
        ),  # fmt: skip
        ("results.csv identical", str(res["identical_results"])),
        (f"load average before ({res['cores']} cores)", load),
    ]
    emit(rows, res, args.json)


if __name__ == "__main__":
    main()
