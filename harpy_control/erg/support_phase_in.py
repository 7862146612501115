"""Phasing a new support set into the ERG's constraints.

When the set of loaded feet changes (a touchdown, a lift-off) the governor's rows change at
once: a foot that has just touched carries less than ``u_z,min`` and, through its impact,
may hold a tangential force beyond the assumed friction; and the prediction of every foot,
anchored to forces measured under the previous support, is off for a moment. No applied
reference can satisfy such rows on the tick they appear, nor during the impact that
follows: they are infeasible by construction, not by anything the reference did.

So for ``duration`` after a change each row may be relaxed by a slack, at most its
violation at the current applied reference and at most a cap that shrinks to zero (a
quintic smoothstep from ``cap_0``)::

    h_phased(x) = h(x) + min(max(0, -h(x_w)), cap_0 (1 - f((t - t_0) / duration)))

A row that holds at ``x_w`` gets no slack, so the governor keeps it as it is; a violated
one is held where it is, not made worse, and tightens to its true value by the window's
end. ``cap_0`` is the larger of the violation when the set changed and a scale of the
rows (the minimum load ``u_z,min``, in newtons): an impact that grows for a few
milliseconds after the touchdown stays inside it.
"""

from __future__ import annotations

import math

import numpy as np

from harpy_control.numerics.profiles import smoothstep

__all__ = ["SupportPhaseIn"]


class SupportPhaseIn:
    """Slack per constraint row after a change of the support set.

    Args:
        duration: Time over which a new set's slack shrinks to zero [s].
    """

    def __init__(self, duration: float = 0.1) -> None:
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f"phase-in duration {duration!r} s must be positive")
        self.duration = float(duration)
        self._key: tuple | None = None
        self._t0 = 0.0
        self._rows = -1
        self._cap0 = 0.0

    def slack(self, t: float, key: tuple, h_now: np.ndarray, scale: float) -> np.ndarray:
        """The slack to add to each row's offset at time ``t`` [s].

        Args:
            t: Time [s].
            key: The support set the rows belong to (any hashable description); a new key
                starts a phase-in.
            h_now: The rows' values at the current applied reference (before the update).
            scale: The rows' natural size (for the cap) [N].
        """
        h_now = np.asarray(h_now, dtype=float)
        violation = np.maximum(-h_now, 0.0)
        if key != self._key or len(h_now) != self._rows:
            self._key = key
            self._t0 = t
            self._rows = len(h_now)
            self._cap0 = max(float(violation.max(initial=0.0)), float(scale))
        _, f, _, _ = smoothstep((t - self._t0) / self.duration)
        return np.minimum(violation, self._cap0 * (1.0 - f))

    @property
    def started(self) -> float:
        """When the current support set began [s]."""
        return self._t0
