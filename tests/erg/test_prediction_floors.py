"""The floors ``bench.bench_erg_prediction`` prints: closed forms on made-up ratios."""

from __future__ import annotations

import numpy as np

from bench.bench_erg_prediction import hold_floors


def _ticks(n: int, every: int) -> np.ndarray:
    return np.arange(0, n, every)


def test_a_ratio_constant_over_each_hold_has_both_floors_zero() -> None:
    t = np.arange(40) * 0.5e-3
    ratio = np.zeros((40, 1, 2))
    ratio[:, 0, 0] = np.repeat([0.1, 0.3, -0.2, 0.05], 10)
    mask = np.ones((40, 1), bool)
    const, line = hold_floors(ratio, mask, _ticks(40, 10), t)
    assert const is not None and const < 1e-12 and line is not None and line < 1e-12


def test_a_ramp_over_each_hold_has_the_closed_form_constant_floor() -> None:
    # a ramp of slope s over n samples: its RMS about its mean is s * sqrt((n^2 - 1) / 12)
    n, slope = 20, 0.01
    t = np.arange(3 * n) * 0.5e-3
    ratio = np.zeros((3 * n, 2, 2))
    ratio[:, 1, 1] = np.tile(slope * np.arange(n), 3)
    mask = np.zeros((3 * n, 2), bool)
    mask[:, 1] = True
    const, line = hold_floors(ratio, mask, _ticks(3 * n, n), t)
    assert const is not None and line is not None
    assert abs(const - slope * np.sqrt((n**2 - 1) / 12.0)) < 1e-12
    assert line < 1e-12


def test_samples_outside_the_mask_are_left_out_and_none_when_nothing_is_in() -> None:
    t = np.arange(10) * 0.5e-3
    ratio = np.zeros((10, 1, 2))
    ratio[5:, 0, 0] = 1.0  # masked out: the floors see a constant
    mask = np.zeros((10, 1), bool)
    mask[:5] = True
    const, _ = hold_floors(ratio, mask, np.array([0]), t)
    assert const == 0.0
    assert hold_floors(ratio, np.zeros((10, 1), bool), np.array([0]), t) == (None, None)
