"""Decisions that never wait on IPOPT (issue 16): Problem 2's fast path as a decision runs it
(a Newton budget, then a verified feasible plan) over the whole range of group times, group
sizes and geometries, each answer re-simulated by the fine integrator onto the target at T;
and whole runs with IPOPT made unavailable by the planners' configuration
(``StrategyConfig.ipopt``), which must still engage every target."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from planners import cptd, nlp
from planners.model import TYPE1, TYPE2, State, resimulate
from planners.strategy import StrategyConfig
from sitl_bridge.runner import run
from sitl_bridge.scenario import load_scenario, parse_scenario
from sitl_bridge.scenario_gen import random_scenario

ROOT = Path(__file__).resolve().parents[2]
DECISION = StrategyConfig()


def group_cases(n_cases: int, seed: int):
    """Groups of 1-5 vehicles 0.3-40 km (log-uniform) from their target at every bearing and
    heading; each member a case at r x its own minimum time, r uniform in [1, 3]."""
    rng = np.random.default_rng(seed)
    cases = []
    while len(cases) < n_cases:
        for _ in range(int(rng.integers(1, 6))):
            vt = (TYPE1, TYPE2)[int(rng.integers(0, 2))]
            dist = float(np.exp(rng.uniform(math.log(300.0), math.log(40000.0))))
            b = rng.uniform(-math.pi, math.pi)
            st = State(dist * math.cos(b), dist * math.sin(b), rng.uniform(-math.pi, math.pi),
                       rng.uniform(121.0, 148.0))  # fmt: skip
            p1 = cptd.solve_problem1(st, (0.0, 0.0), vt)
            if p1.ok:
                cases.append((st, vt, float(rng.uniform(1.0, 3.0)) * p1.time_s, p1))
    return cases[:n_cases]


@pytest.mark.slow
def test_problem2_decision_path_resimulates_onto_the_target_at_the_group_time():
    """200 seeded cases, no IPOPT, at most ``decision_starts`` Newton starts: every answer is
    a plan that the fine integrator (0.05 s RK4, steps on the control switches; the model's
    lags are 1 s and 5 s) flies onto the target at T. Measured: 194 of 200 answered (the other
    6, targets 0.4-0.8 km away with T under 15 s, are ones the NLP alone fails on too)."""
    answered, nlp_fails_too = 0, 0
    for st, vt, T, p1 in group_cases(200, 1616):
        sol = cptd.solve_problem2(
            st, (0.0, 0.0), vt, T, min_time=p1, ipopt=False, max_starts=DECISION.decision_starts
        )
        if not sol.ok:
            ref = cptd.solve_problem2(st, (0.0, 0.0), vt, T, min_time=p1, use_fast=False)
            nlp_fails_too += not ref.ok
            continue
        answered += 1
        assert sol.status in ("optimal", "feasible") and sol.time_s == pytest.approx(T)
        assert sol.plan.duration_s == pytest.approx(T, abs=1e-6)
        ts, xs = resimulate(sol.plan, st, vt, dt_s=0.05)
        d = np.hypot(xs[:, 0], xs[:, 1])
        k = int(np.argmin(d))
        assert d[-1] <= 0.002  # ends on the target (measured: at most 0.0010 m)
        assert abs(ts[k] - T) <= 0.05  # measured 0 (the integrator's point at T; its step 0.05 s)
    assert answered >= 190  # measured 194 (193 before the fourth round)
    assert nlp_fails_too >= 200 - answered - 3  # what it leaves, the NLP mostly fails too


def _no_ipopt(scenario):
    return replace(scenario, planner=replace(scenario.planner, ipopt=False))


def _engages_without_ipopt(scenario) -> None:
    before = nlp.ipopt_solves
    result = run(_no_ipopt(scenario))
    assert nlp.ipopt_solves == before  # no IPOPT solve anywhere in the run
    assert result.all_engaged, result.unengaged
    for att in result.attempts:
        if att.engaged:
            assert att.spread_s <= 0.1  # measured at most 0.03 s


@pytest.mark.slow
@pytest.mark.parametrize("name", ["example1", "example2", "example3"])
def test_examples_engage_every_target_with_ipopt_unavailable(name):
    _engages_without_ipopt(load_scenario(ROOT / "scenarios" / f"{name}.yaml"))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(10))
def test_random_scenarios_engage_every_target_with_ipopt_unavailable(seed):
    m = 3 + seed % 6
    text = random_scenario(m, 4 + seed % 5, (1, min(4, m)), seed=1600 + seed)
    _engages_without_ipopt(parse_scenario(text, f"random{seed}"))


def test_ipopt_off_is_the_default_and_a_replan_path_exists():
    """The planners' default never waits on IPOPT; a near-target Problem 1 (where the closed
    form hands over to the NLP) and a Problem 3 inside the circle answer without it."""
    assert StrategyConfig().ipopt is False
    before = nlp.ipopt_solves
    st = State(0.0, 0.0, 0.0, 135.0)
    p1 = cptd.solve_problem1(st, (300.0, 500.0), TYPE1, ipopt=False)
    assert p1.ok and p1.method in ("newton", "feasible")
    _ts, xs = resimulate(p1.plan, st, TYPE1, dt_s=0.01)
    assert math.hypot(xs[-1, 0] - 300.0, xs[-1, 1] - 500.0) <= 1.0
    p3 = cptd.solve_problem3(st, (300.0, 500.0), 1500.0, TYPE1, 0, ipopt=False)
    assert p3.ok
    assert nlp.ipopt_solves == before
    ref = cptd.solve_problem1(st, (300.0, 500.0), TYPE1)  # with IPOPT: the reference
    assert p1.time_s <= 1.01 * ref.time_s  # measured: the same time to 1e-6
