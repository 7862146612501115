"""The tutorials run: each notebook under ``docs/tutorials/`` (jupytext Markdown), converted
to a script and run top to bottom in a fresh folder, as a reader running every cell would.
A notebook's own ``assert`` cells say what its outcome must be; a failing one fails here."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import jupytext
import pytest
from conftest import ROOT

#: Runs a script as a notebook's kernel runs its cells: in ``__main__``, without a file behind
#: it (a process that Dask's local cluster spawns then does not run the notebook again).
AS_A_KERNEL = "import sys; exec(compile(open(sys.argv[1]).read(), sys.argv[1], 'exec'))"

TUTORIALS = sorted(p for p in (ROOT / "docs" / "tutorials").glob("*.md") if p.name != "index.md")


def test_there_are_three_tutorials_and_the_index_lists_each() -> None:
    assert len(TUTORIALS) >= 3
    index = (ROOT / "docs" / "tutorials" / "index.md").read_text(encoding="utf-8")
    for path in TUTORIALS:
        assert f"]({path.name})" in index, path.name


@pytest.mark.parametrize("path", TUTORIALS, ids=[p.stem for p in TUTORIALS])
def test_the_tutorial_runs(path: Path, tmp_path: Path) -> None:
    notebook = jupytext.read(path)
    code = [c for c in notebook.cells if c.cell_type == "code"]
    assert code and any("assert " in c.source for c in code), "a tutorial checks its outcome"
    script = tmp_path / f"{path.stem}.py"
    script.write_text(jupytext.writes(notebook, fmt="py:percent"), encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    env.pop("HARPY_KERNEL_BUILD", None)
    done = subprocess.run(
        [sys.executable, "-c", AS_A_KERNEL, script.name], cwd=tmp_path,
        capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip
    assert done.returncode == 0, f"{path.name}:\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"
