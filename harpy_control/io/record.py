"""The record of a run, and its ``.npz`` I/O.

Both the simulator (which writes it) and the viewer (which reads it) import this module, so
it lives here, below both. A record holds everything needed to replay the run and to
recompute its metrics: the arrays of every step, the URDF text and the scenario used.

Array keys (N rows, one per simulation step): ``t``, ``q``, ``v``, ``tau`` (applied joint
torques), ``thrust`` (N x n_thrusters x 3, world), ``grf`` (N x n_feet x 3, world),
``foot_pos`` (N x n_feet x 3), ``foot_surface`` (surface id per foot, -1 for none),
``bristle`` (ground model state), ``tau_saturated``, ``thrust_saturated``, ``mode``; the
contact truth of every step (``sim.loop.contact_truth``): ``grf_normal`` (each foot's force
along its surface's normal [N]), ``friction_use`` (``|f_t| / f_n`` of a loaded foot, NaN
otherwise) and ``foot_mu_s`` (the static friction of the surface under each foot);
``substeps`` (the RK4 substeps each step was taken in: 1, or 10 or 100 for a step retaken
at a stiff contact); and
``signal/<name>`` for each controller signal (held between ticks, NaN before the first).
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harpy_control.exceptions import RecordError
from harpy_control.io.atomic_file import write_atomic

__all__ = ["Record", "REQUIRED_KEYS", "SIGNAL_PREFIX"]

SIGNAL_PREFIX = "signal/"
REQUIRED_KEYS = ("t", "q", "v", "tau", "thrust", "grf", "foot_pos", "foot_surface", "mode")
_FORMAT = 1


@dataclass
class Record:
    """A run: arrays by key, and the texts that produced it.

    Attributes:
        arrays: Per-step arrays (see module docstring).
        urdf: The URDF text the run used.
        scenario: The scenario, as a JSON-compatible dict.
        mode_names: Name of each value of ``arrays["mode"]``.
        status: ``"ok"``, ``"fell"``, ``"diverged"``, ``"error"`` (a controller raised),
            ``"interrupted"`` (stopped by a signal) or ``"commands_replaced"`` (see
            :meth:`sim.loop.simulator.Simulator.run`).
        message: Why the run ended early (or what was replaced), or ``""``.
        meta: Run facts that are not per step (``dt``, ``wall_s``, ``total_mass``, ...).
        error: What a controller raised when ``status`` is ``"error"`` (its traceback
            with it: ``harpy run --debug`` prints it); in memory only, never saved.
    """

    arrays: dict[str, np.ndarray]
    urdf: str
    scenario: dict[str, Any]
    mode_names: tuple[str, ...] = ("none",)
    status: str = "ok"
    message: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    error: BaseException | None = field(default=None, compare=False, repr=False)

    def __getitem__(self, key: str) -> np.ndarray:
        try:
            return self.arrays[key]
        except KeyError as exc:
            raise RecordError(f"record has no '{key}' (keys: {sorted(self.arrays)})") from exc

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """Controller signals by name."""
        n = len(SIGNAL_PREFIX)
        return {k[n:]: v for k, v in self.arrays.items() if k.startswith(SIGNAL_PREFIX)}

    @property
    def duration(self) -> float:
        """Simulated time covered by the record [s]."""
        return float(len(self["t"]) * self.meta.get("dt", 0.0))

    def save(self, path: str | Path) -> Path:
        """Write the record to ``path`` atomically (a temporary file, then rename)."""
        path = Path(path)
        payload: dict[str, Any] = {k: np.asarray(v) for k, v in self.arrays.items()}
        header = {
            "format": _FORMAT,
            "mode_names": list(self.mode_names),
            "status": self.status,
            "message": self.message,
            "meta": self.meta,
        }
        payload["__header__"] = np.array(json.dumps(header, sort_keys=True))
        payload["__urdf__"] = np.array(self.urdf)
        payload["__scenario__"] = np.array(json.dumps(self.scenario, sort_keys=True))
        return write_atomic(
            path, lambda fh: np.savez_compressed(fh, **payload), "record", RecordError
        )

    @classmethod
    def load(cls, path: str | Path) -> Record:
        """Read a record written by :meth:`save`.

        Raises:
            RecordError: The file is missing, not a record, or lacks a required key.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as npz:
                data = {k: npz[k] for k in npz.files}
        except FileNotFoundError as exc:
            raise RecordError(f"record '{path}' does not exist") from exc
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
            raise RecordError(f"'{path}' is not a harpy run record (.npz): {exc}") from exc
        try:
            header = json.loads(str(data.pop("__header__")))
            urdf = str(data.pop("__urdf__"))
            scenario = json.loads(str(data.pop("__scenario__")))
        except (KeyError, json.JSONDecodeError) as exc:
            raise RecordError(f"'{path}' is not a harpy run record") from exc
        missing = [k for k in REQUIRED_KEYS if k not in data]
        if missing:
            raise RecordError(f"record '{path}' lacks {missing}")
        return cls(
            arrays=data,
            urdf=urdf,
            scenario=scenario,
            mode_names=tuple(header["mode_names"]),
            status=header["status"],
            message=header["message"],
            meta=header["meta"],
        )
