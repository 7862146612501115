"""The documentation site builds: ``mkdocs build --strict`` (Material, the API reference by
mkdocstrings, the parameter tables by ``tools/mkdocs_hooks.py``), so that a broken link, a
missing page, an anchor or a reference that does not resolve, or a docstring the reference
cannot read fails the suite. Every page in ``docs/`` is in the navigation."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from conftest import ROOT


def test_mkdocs_build_strict_passes_without_a_warning(tmp_path: Path) -> None:
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip
    log = done.stdout + done.stderr
    assert done.returncode == 0, log[-4000:]
    warnings = [ln for ln in log.splitlines() if re.match(r"\s*(WARNING|ERROR)\b", ln)]
    assert warnings == [], "\n".join(warnings)
    site = tmp_path / "site"
    for page in ("index.html", "controllers/index.html", "reference/sim/index.html",
                 "tutorials/sweep/index.html", "scenario.schema.json"):  # fmt: skip
        assert (site / page).is_file(), page
    # the generated parameter table and the API reference are in the pages
    controllers = (site / "controllers" / "index.html").read_text(encoding="utf-8")
    assert "erg_deceleration_g" in controllers and "min_load_fraction" in controllers
    reference = (site / "reference" / "sim" / "index.html").read_text(encoding="utf-8")
    assert 'id="sim.scenario.run.run_scenario"' in reference


def test_the_hook_tables_every_field_of_a_dataclass() -> None:
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import dataclasses

        import mkdocs_hooks

        from harpy_control.walking.params import WalkingParams
    finally:
        sys.path.remove(str(ROOT / "tools"))
    table = mkdocs_hooks.fields_table("harpy_control.walking.params.WalkingParams")
    names = re.findall(r"^\| `(\w+)` \|", table, flags=re.M)
    assert names == [f.name for f in dataclasses.fields(WalkingParams)]
    assert "| `steps` | `13` |" in table

    @dataclasses.dataclass
    class Undocumented:
        """No attributes section."""

        x: float = 1.0

    mkdocs_hooks.Undocumented = Undocumented  # type: ignore[attr-defined]
    try:
        mkdocs_hooks.fields_table("mkdocs_hooks.Undocumented")
    except ValueError as exc:
        assert "['x']" in str(exc)
    else:
        raise AssertionError("a field without a description must fail the build")


def test_every_page_is_in_the_navigation() -> None:
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    pages = sorted(p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md"))
    assert pages and [p for p in pages if p not in config] == []
