"""Mutation score of the physics and control core: mutmut over a copy of the tree.

Usage (from the repository root; CPU heavy, so nice it on a shared machine)::

    nice -n 19 python tools/mutation_score.py                   # the whole core
    nice -n 19 python tools/mutation_score.py sim/physics/ground.py     # one module, to size a run
    python tools/mutation_score.py --report-only --workdir DIR  # re-read a finished run

The tree's tracked files are copied to ``--workdir`` (default: a fresh temporary
directory), a ``[tool.mutmut]`` section naming the modules and a small, targeted test
selection (``TESTS``: unit tests with closed-form and finite-difference references, no
scenario runs) is appended to the copy's ``pyproject.toml``, and ``mutmut run`` mutates the
modules there; the tree itself is never written. mutmut runs each mutant against the tests
that cover the mutated function only.

The kill rate is ``killed / (mutants - equivalent - unchecked)``; a timeout or a crash of the tests
counts as killed, a mutant that no test covers as a survivor. The mutants judged
equivalent (the program behaves the same) are listed in ``tools/mutation_equivalents.toml``
with the reason, keyed by mutmut's name and the mutated line, so an entry that no longer
matches its mutant (the source moved) is reported as stale and not subtracted; a function
listed there as unreachable (code that no valid input runs) has its mutants subtracted only
while no test reaches it. ``docs/mutation.md`` has the figures and the reasons.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: The physics and control core: ground, integrator, dynamics, gait, IK, VLIP, governor,
#: GRF constraints, the flight model, the MPC's references and condensing, the MPC.
CORE = (
    "sim/physics/ground.py",
    "sim/physics/integrator.py",
    "sim/physics/dynamics.py",
    "harpy_control/walking/bezier_gait.py",
    "harpy_control/robot/leg_ik.py",
    "harpy_control/robot/leg_kinematics.py",
    "harpy_control/walking/vlip.py",
    "harpy_control/erg/governor.py",
    "harpy_control/erg/grf_constraints.py",
    "harpy_control/flight/two_body_model.py",
    "harpy_control/flight/references.py",
    "harpy_control/flight/condensing.py",
    "harpy_control/flight/qp_solvers.py",
    "harpy_control/flight/mpc.py",
)

#: The tests mutmut may run (it picks, per mutant, those that cover the mutated function).
TESTS = (
    "tests/physics/test_ground.py",
    "tests/physics/test_ground_closed_form.py",
    "tests/physics/test_integrator.py",
    "tests/physics/test_dynamics.py",
    "tests/walking/test_gait_ik.py",
    "tests/robot/test_inverse_kinematics.py",
    "tests/robot/test_leg_kinematics.py",
    "tests/control/test_vlip_frontal.py",
    "tests/erg/test_reference_governor.py",
    "tests/erg/test_erg_closed_form.py",
    "tests/erg/test_grf_constraints.py",
    "tests/erg/test_erg_edges.py",
    "tests/walking/test_vlip_closed_form.py",
    "tests/erg/test_grf_closed_form.py",
    "tests/flight/test_two_body_model.py",
    "tests/flight/test_flight_mpc.py",
    "tests/flight/test_flight_edges.py",
    "tests/twins/test_mpc_kernel.py",
    "tests/twins/test_ik_kernel.py",
    "tests/twins/test_erg_kernel.py",
    "tests/physics/test_friction_patches.py",
    "tests/physics/test_disturbances.py",
    "tests/numerics/test_linalg3.py",
)

EQUIVALENTS = ROOT / "tools" / "mutation_equivalents.toml"
KILLED = {"killed", "timeout", "segfault", "caught by type check"}


def copy_tree(workdir: Path) -> None:
    """Copy the tracked files of the tree (as they are on disk) into ``workdir``."""
    files = subprocess.run(
        ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True
    ).stdout.split(b"\0")
    for name in filter(None, files):
        rel = Path(name.decode())
        src = ROOT / rel
        if not src.is_file():
            continue
        dst = workdir / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)
    # the controllers' compiled twins, where they are built: so that the tests of the code
    # that hands them their numbers and checks them (tests/twins/, which choose the compiled
    # twin themselves) reach it; the Python references run as HARPY_* = python says
    for twin in ("harpy_control.flight._harpy_mpc", "harpy_control.robot._harpy_ik",
                 "harpy_control.erg._harpy_erg"):  # fmt: skip
        spec = importlib.util.find_spec(twin)
        if spec is not None and spec.origin:
            built = Path(spec.origin)
            shutil.copy2(built, workdir.joinpath(*twin.split(".")[:-1], built.name))


def configure(workdir: Path, modules: list[str], tests: list[str]) -> None:
    """Append the mutmut section to the copy's pyproject.toml."""
    as_toml = lambda xs: "[" + ", ".join(json.dumps(x) for x in xs) + "]"  # noqa: E731
    section = f"""

[tool.mutmut]
source_paths = ["sim", "harpy_control"]
only_mutate = {as_toml(modules)}
also_copy = ["urdf", "viz", "examples", "bench"]
pytest_add_cli_args_test_selection = {as_toml(tests)}
pytest_add_cli_args = ["-p", "no:cacheprovider", "-q", "-x", "-W", "ignore"]
"""
    with open(workdir / "pyproject.toml", "a", encoding="utf-8") as fh:
        fh.write(section)


def mutmut(workdir: Path, *args: str, **kwargs) -> subprocess.CompletedProcess:
    """Run the mutmut beside this interpreter in ``workdir``, the physics, the MPC's tick,
    the IK and the ERG on the Python path (``HARPY_KERNEL``, ``HARPY_MPC``, ``HARPY_IK``,
    ``HARPY_ERG`` = ``python``: the mutants are in the Python references; the compiled
    twins, built from the unmutated sources, would hide them)."""
    exe = Path(sys.executable).with_name("mutmut")
    python_path = ("HARPY_KERNEL", "HARPY_MPC", "HARPY_IK", "HARPY_ERG")
    env = {**os.environ, **{name: "python" for name in python_path}}
    return subprocess.run([str(exe), *args], cwd=workdir, text=True, env=env, **kwargs)


def _read_meta(meta: Path) -> dict:
    """One ``.meta`` file; a run still going may be rewriting it: read it again then."""
    for _ in range(20):
        try:
            return json.loads(meta.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            time.sleep(0.1)
    return json.loads(meta.read_text(encoding="utf-8"))


def results(workdirs: list[Path]) -> tuple[dict[str, str], dict[str, Path]]:
    """Status of every mutant (mutmut's ``.meta`` files) by mutant name, and the run it
    comes from: the first of ``workdirs`` (runs over the same tree) that checked it."""
    from mutmut.stats import status_by_exit_code

    out: dict[str, str] = {}
    where: dict[str, Path] = {}
    for workdir in workdirs:
        for meta in sorted((workdir / "mutants").rglob("*.py.meta")):
            data = _read_meta(meta)
            for key, code in data["exit_code_by_key"].items():
                st = status_by_exit_code[code]
                if out.get(key, "not checked") == "not checked":
                    out[key], where[key] = st, workdir
    return out, where


def mutated_line(workdir: Path, name: str) -> str:
    """The ``+`` line of a mutant's diff, stripped (what the equivalents file quotes)."""
    diff = mutmut(workdir, "show", name, capture_output=True).stdout
    plus = [ln[1:].strip() for ln in diff.splitlines() if ln.startswith("+") and ln[1:2] != "+"]
    return plus[0] if plus else ""


def load_equivalents() -> tuple[dict[str, dict[str, str]], dict[str, str]]:
    """The equivalent mutants (name -> {line, reason}) and the unreachable functions
    (mutmut's function name -> reason: their mutants count as equivalent only while no
    selected test reaches them, status "no tests")."""
    if not EQUIVALENTS.exists():
        return {}, {}
    with open(EQUIVALENTS, "rb") as fh:
        data = tomllib.load(fh)
    one = {e["mutant"]: e for e in data.get("equivalent", [])}
    dead = {e["function"]: e["reason"] for e in data.get("unreachable", [])}
    return one, dead


def report(workdirs: list[Path], modules: list[str]) -> float:
    """Print the kill rate per module and overall, the survivors, and return the rate [%]."""
    workdir = workdirs[0]
    status, where = results(workdirs)
    wanted = {m.removesuffix(".py").replace("/", ".") for m in modules}
    status = {
        k: v for k, v in status.items() if k.split("__mutmut_")[0].rsplit(".", 1)[0] in wanted
    }
    if not status:
        raise SystemExit(f"no mutmut results under {workdir / 'mutants'}")
    equivalents, unreachable = load_equivalents()
    equivalent: set[str] = {
        name
        for name, st in status.items()
        if st == "no tests" and name.split("__mutmut_")[0] in unreachable
    }
    for name, entry in equivalents.items():
        if status.get(name) not in ("survived", "no tests"):
            continue
        if mutated_line(where[name], name) == entry["line"].strip():
            equivalent.add(name)
        else:
            print(f"stale equivalent entry (its mutant changed): {name}")
    by_module: dict[str, Counter] = {}
    survivors: list[str] = []
    for name, st in sorted(status.items()):
        module = name.split("__mutmut_")[0].rsplit(".", 1)[0]
        c = by_module.setdefault(module, Counter())
        c["total"] += 1
        if st == "not checked":  # a run stopped early: neither killed nor survived
            c["unchecked"] += 1
        elif name in equivalent:
            c["equivalent"] += 1
        elif st in KILLED:
            c["killed"] += 1
        else:
            c["survived"] += 1
            survivors.append(f"{name}: {st}")
    total: Counter = Counter()
    print(
        f"{'module':34s} {'mutants':>8s} {'killed':>7s} {'equiv':>6s} {'surv':>5s} "
        f"{'unchecked':>9s} {'rate':>7s}"
    )

    def line(name: str, c: Counter) -> float:
        rate = 100.0 * c["killed"] / max(1, c["killed"] + c["survived"])
        print(
            f"{name:34s} {c['total']:8d} {c['killed']:7d} {c['equivalent']:6d} "
            f"{c['survived']:5d} {c['unchecked']:9d} {rate:6.1f}%"
        )
        return rate

    for module, c in sorted(by_module.items()):
        total.update(c)
        line(module, c)
    rate = line("all", total)
    (workdir / "survivors.txt").write_text("\n".join(survivors) + "\n", encoding="utf-8")
    print(
        f"kill rate of non-equivalent mutants: {rate:.1f} % ({len(survivors)} survivors, "
        f"listed in {workdir / 'survivors.txt'}; `mutmut show NAME` there shows one)"
    )
    if total["unchecked"]:
        print(f"{total['unchecked']} mutants not checked (the run was stopped): rerun to finish")
    return rate


def main(argv: list[str] | None = None) -> int:
    """Command line: see the module docstring."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "modules", nargs="*", help=f"files to mutate (default: {len(CORE)} core modules)"
    )
    ap.add_argument("--workdir", type=Path, help="where the copy and mutmut's results go")
    ap.add_argument("--max-children", type=int, default=1, help="parallel mutants (default 1)")
    ap.add_argument("--report-only", action="store_true", help="only read a finished run")
    ap.add_argument(
        "--also",
        type=Path,
        action="append",
        default=[],
        help="with --report-only: another run's workdir over the same tree (a mutant's "
        "status is taken from the first run that checked it)",
    )
    args = ap.parse_args(argv)
    modules = args.modules or list(CORE)
    for m in modules:
        if not (ROOT / m).is_file():
            ap.error(f"no such module: {m}")
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix="harpy-mutation-"))
    if not args.report_only:
        if workdir.exists() and any(workdir.iterdir()):
            ap.error(f"--workdir {workdir} is not empty (use --report-only to read it)")
        workdir.mkdir(parents=True, exist_ok=True)
        copy_tree(workdir)
        tests = [t for t in TESTS if (workdir / t).is_file()]
        configure(workdir, modules, tests)
        print(f"mutating {len(modules)} modules in {workdir} against {len(tests)} test files")
        log = workdir / "mutmut.log"
        with open(log, "w", encoding="utf-8") as fh:
            run = mutmut(
                workdir, "run", "--max-children", str(args.max_children), stdout=fh, stderr=fh
            )
        if run.returncode != 0:
            tail = log.read_text(encoding="utf-8", errors="replace")[-2000:]
            print(f"{tail}\nmutmut run exited with {run.returncode} (log: {log})", file=sys.stderr)
            return 1
    report([workdir, *args.also], modules)
    return 0


if __name__ == "__main__":
    sys.exit(main())
