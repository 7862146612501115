"""Sweep distributions and per-sample seeds: parsing, refusals, draws, independence from
the order samples are planned in."""

from __future__ import annotations

import numpy as np
import pytest

from harpy_control.exceptions import SweepError
from sim.sweep.distributions import Choice, Normal, Scaled, Uniform, parse_distribution
from sim.sweep.runner import make_spec, plan_samples


def test_forms_parse() -> None:
    assert parse_distribution("uniform(0.4, 0.8)") == Uniform(0.4, 0.8, "uniform(0.4, 0.8)")
    assert parse_distribution("normal(1,0.1)") == Normal(1.0, 0.1, "normal(1,0.1)")
    assert parse_distribution("choice(1, 2.5, true, walk)").options == (1, 2.5, True, "walk")
    assert parse_distribution("scaled(ground.mu_s,0.9)") == Scaled(
        "ground.mu_s", 0.9, "scaled(ground.mu_s,0.9)"
    )


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("uniform(1)", "uniform takes 2 arguments"),
        ("uniform(a,1)", "'a' is not a number"),
        ("uniform(2,1)", "a <= b"),
        ("uniform(0,inf)", "not finite"),
        ("normal(0,-1)", "sigma >= 0"),
        ("choice()", "at least one option"),
        ("choice(1,,2)", "an empty choice"),
        ("beta(1,2)", "unknown 'beta'"),
        ("0.5", "is not one of"),
        ("scaled(,2)", "scaled takes 2 arguments"),
    ],
)
def test_malformed_distributions_are_refused(text, needle) -> None:
    with pytest.raises(SweepError) as err:
        parse_distribution(text)
    assert needle in str(err.value)


def test_draws_follow_their_distribution() -> None:
    rng = np.random.default_rng(0)
    u = np.array([Uniform(-1.0, 3.0).draw(rng) for _ in range(20000)])
    assert u.min() >= -1.0 and u.max() <= 3.0
    assert u.mean() == pytest.approx(1.0, abs=6 * 4 / np.sqrt(12 * 20000))
    n = np.array([Normal(2.0, 0.5).draw(rng) for _ in range(20000)])
    assert n.std() == pytest.approx(0.5, rel=6 * np.sqrt(0.5 / 20000))
    c = [Choice((1, 2, 3)).draw(rng) for _ in range(3000)]
    assert {1, 2, 3} == set(c) and abs(c.count(1) - 1000) < 6 * np.sqrt(3000 * 2 / 9)


def test_a_samples_values_depend_on_its_index_and_the_seed_only() -> None:
    spec = make_spec("walk", 10, 7, ["ground.mu_s=uniform(0.4,0.8)", "x=choice(1,2)"], "o")
    forward = plan_samples(spec, range(10))
    backward = plan_samples(spec, range(9, -1, -1))[::-1]
    alone = [plan_samples(spec, [i])[0] for i in range(10)]
    assert forward == backward == alone
    assert len({seed for _, seed, _ in forward}) == 10
    other = plan_samples(make_spec("walk", 10, 8, ["ground.mu_s=uniform(0.4,0.8)"], "o"), [0])
    assert other[0][2]["ground.mu_s"] != forward[0][2]["ground.mu_s"]


def test_spec_refusals() -> None:
    with pytest.raises(SweepError, match="twice"):
        make_spec("walk", 2, 0, ["a=choice(1)", "a=choice(2)"], "o")
    with pytest.raises(SweepError, match="nothing to vary"):
        make_spec("walk", 2, 0, [], "o")
    with pytest.raises(SweepError, match="--samples"):
        make_spec("walk", 0, 0, ["a=choice(1)"], "o")
    with pytest.raises(SweepError, match="not both"):
        make_spec("walk", 2, 0, ["a=choice(1)"], "o", workers=2, scheduler="tcp://x:1")
