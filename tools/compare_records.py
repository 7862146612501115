"""Run every built-in scenario and compare the records of two trees, bit for bit.

A refactor that moves code must not move a single bit of what the simulated robot does.
This script runs each built-in scenario through the ``harpy`` command line of the
environment it is run in (so with the tree that environment has installed) and keeps the
records; then compares two such sets array by array::

    python tools/compare_records.py run DIR_BEFORE      # on the tree before the change
    python tools/compare_records.py run DIR_AFTER       # on the tree after it
    python tools/compare_records.py compare DIR_BEFORE DIR_AFTER

``compare`` exits 1 when any record differs and names the scenario and the keys. Every
array of the record is compared with ``numpy.array_equal`` (NaN equal to NaN, dtype and
shape too), and so are the URDF text, the scenario, the mode names, the status, the
message and the run facts (``meta``), except what the wall clock gives: the signals
``erg_us``, ``mpc_solve_us``, ``mpc_tick_us`` and ``mpc_late`` and the facts ``wall_s``
and ``rtf``, which differ between two runs of one tree, and but for the module path of each
controller's class (``meta["controllers"]``), which is compared after translating a moved
module's old path to its new one (``harpy_control.compat.MOVED`` and the tables of ``sim``
and ``viz``): a move renames, it does not change what ran. The run's exit code is compared
too. The built-in scenarios are the files of the package's scenario folder, found through
``sim.load_scenario``'s own list, so a scenario added later is compared too.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

#: Per-step signals that come from the wall clock (solver and tick times, a late flag).
CLOCK_SIGNALS = frozenset({"erg_us", "mpc_solve_us", "mpc_tick_us", "mpc_late"})
#: Run facts that come from the wall clock.
CLOCK_META = frozenset({"wall_s", "rtf"})
#: The robot a built-in scenario is written for, where it is not Harpy (its file says so).
ROBOT_OF = {"jump_bolt": "bolt"}


def builtin_scenarios() -> list[str]:
    """The names of the built-in scenarios of the installed package, sorted."""
    code = "import sim; print('\\n'.join(sim.builtin_scenario_names()))"
    try:
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout
    except subprocess.CalledProcessError:  # a tree from before the list had a name
        code = (
            "import pathlib, sim; "
            "print('\\n'.join(sorted(p.stem for p in "
            "(pathlib.Path(sim.__file__).parent / 'scenarios').glob('*.toml'))))"
        )
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout
    return [line for line in out.splitlines() if line]


def run_all(out: Path, names: list[str]) -> None:
    """Run each scenario with ``harpy run NAME --log out/NAME.npz``; keep the exit codes."""
    out.mkdir(parents=True, exist_ok=True)
    harpy = Path(sys.executable).with_name("harpy")
    codes: dict[str, int] = {}
    for name in names:
        cmd = [str(harpy), "run", name, "--log", str(out / f"{name}.npz"), "--no-progress"]
        if name in ROBOT_OF:
            cmd += ["--robot", ROBOT_OF[name]]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ))
        codes[name] = proc.returncode
        print(f"{name}: exit {proc.returncode}", flush=True)
    (out / "exit_codes.json").write_text(json.dumps(codes, indent=1, sort_keys=True) + "\n")


def _npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def moved_modules() -> dict[str, str]:
    """Old module path -> new, from the installed package's alias tables (empty for a tree
    from before the moves)."""
    try:
        import sim
        import viz
        from harpy_control.compat import MOVED
    except ImportError:
        return {}
    return {**MOVED, **getattr(sim, "_MOVED", {}), **getattr(viz, "_MOVED", {})}


def _header_without_clock(text: str, moved: dict[str, str]) -> dict:
    header = json.loads(text)
    meta = {k: v for k, v in header.get("meta", {}).items() if k not in CLOCK_META}
    for entry in meta.get("controllers", []):
        if isinstance(entry, dict) and ":" in str(entry.get("class", "")):
            module, _, name = entry["class"].partition(":")
            entry["class"] = f"{moved.get(module, module)}:{name}"
    header["meta"] = meta
    return header


def differences(a: Path, b: Path) -> list[str]:
    """The keys in which the records ``a`` and ``b`` differ (empty: the same record)."""
    x, y = _npz(a), _npz(b)
    moved = moved_modules()
    clock = {f"signal/{name}" for name in CLOCK_SIGNALS}
    keys = (set(x) | set(y)) - clock
    out = []
    for key in sorted(keys):
        if key not in x or key not in y:
            out.append(f"{key} (only in {'the first' if key in x else 'the second'})")
        elif key == "__header__":
            if _header_without_clock(str(x[key]), moved) != _header_without_clock(
                str(y[key]), moved
            ):
                out.append(key)
        elif x[key].dtype != y[key].dtype or x[key].shape != y[key].shape:
            out.append(f"{key} (dtype or shape)")
        elif not np.array_equal(x[key], y[key], equal_nan=x[key].dtype.kind in "fc"):
            out.append(key)
    return out


def compare(a: Path, b: Path) -> int:
    """Print, per scenario, whether its two records are the same; 1 if any differ."""
    codes_a = json.loads((a / "exit_codes.json").read_text())
    codes_b = json.loads((b / "exit_codes.json").read_text())
    names = sorted(set(codes_a) | set(codes_b))
    bad = 0
    for name in names:
        if name not in codes_a or name not in codes_b:
            print(f"{name}: run in one tree only")
            bad += 1
            continue
        diff = differences(a / f"{name}.npz", b / f"{name}.npz")
        if codes_a[name] != codes_b[name]:
            diff.insert(0, f"exit code {codes_a[name]} -> {codes_b[name]}")
        print(f"{name}: {'the same record' if not diff else 'DIFFERS in ' + ', '.join(diff)}")
        bad += bool(diff)
    print(f"{len(names) - bad} same, {bad} differ")
    return 1 if bad else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    run = sub.add_parser("run", help="run every built-in scenario, keep the records")
    run.add_argument("out", type=Path)
    run.add_argument("--scenario", action="append", help="only these (default: all)")
    cmp_ = sub.add_parser("compare", help="compare two sets of records bit for bit")
    cmp_.add_argument("a", type=Path)
    cmp_.add_argument("b", type=Path)
    args = parser.parse_args(argv)
    if args.cmd == "run":
        run_all(args.out, args.scenario or builtin_scenarios())
        return 0
    return compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
