"""The referee judges from every frame's ground truth: closest approach, one arrival a pass,
early passes, given-up attempts."""

from __future__ import annotations

import numpy as np
import pytest

from sitl_bridge.world.referee import Referee, RefereeRules


def _fly(ref: Referee, start, velocity, t0: float, t1: float, h: float = 0.5):
    """One vehicle in a straight line, advanced in steps of 5 frames of h/5."""
    pos = np.array(start, float)
    t = t0
    out = []
    while t < t1 - 1e-9:
        frames = np.array([pos + velocity * h * (k + 1) / 5 for k in range(5)])[:, None, :]
        pos = frames[-1, 0]
        t += h
        out += ref.frames(frames, t, [True])
    return out


def test_an_arrival_is_the_closest_approach_of_the_pass_once():
    ref = Referee([1], [(7, 1000.0, 20.0, 1)], RefereeRules(50.0, 1.0))
    ref.start(np.array([[0.0, 0.0]]))
    ref.assign(7, (1,), 0.0, 10.0)
    got = _fly(ref, (0.0, 0.0), np.array([100.0, 0.0]), 0.0, 20.0)
    (p,) = got
    assert p.time_s == pytest.approx(10.0, abs=1e-9) and p.miss_m == pytest.approx(20.0)
    (j,) = ref.judgements
    assert j.engaged and j.spread_s == 0.0 and dict(j.miss_m)[1] == pytest.approx(20.0)
    assert len(ref.passes) == 1  # one pass, one record


def test_a_pass_long_before_the_planned_time_does_not_count():
    ref = Referee([1], [(7, 1000.0, 0.0, 1)], RefereeRules(50.0, 1.0, early_pass_s=10.0))
    ref.start(np.array([[0.0, 0.0]]))
    ref.assign(7, (1,), 0.0, 60.0)  # planned for 60 s; the pass at 10 s is too early
    assert _fly(ref, (0.0, 0.0), np.array([100.0, 0.0]), 0.0, 20.0) == []
    assert len(ref.passes) == 1 and not ref.judgements


def test_an_attempt_the_planner_gave_up_is_not_engaged_later():
    """Review finding: with nobody near a target the given-up attempt was never closed, and a
    pass long after the grace period engaged it."""
    ref = Referee([1], [(7, 2000.0, 0.0, 1)], RefereeRules(50.0, 1.0, release_grace_s=2.0))
    ref.start(np.array([[0.0, 0.0]]))
    ref.assign(7, (1,), 0.0, 20.0)
    _fly(ref, (0.0, 0.0), np.array([15.0, 0.0]), 0.0, 1.0)
    ref.given_up(7, 1.0, "vehicle 1 lost")
    _fly(ref, (15.0, 0.0), np.array([100.0, 0.0]), 1.0, 30.0)
    (j,) = ref.judgements
    assert not j.engaged and "gave it up" in j.reason and 7 not in ref.engaged


def test_arrivals_within_the_grace_after_the_planner_gave_up_still_count():
    ref = Referee([1], [(7, 1000.0, 0.0, 1)], RefereeRules(50.0, 1.0, release_grace_s=2.0))
    ref.start(np.array([[0.0, 0.0]]))
    ref.assign(7, (1,), 0.0, 10.0)
    _fly(ref, (0.0, 0.0), np.array([100.0, 0.0]), 0.0, 9.5)
    ref.given_up(7, 9.5, "engaged in its view")  # the planner's extrapolation was early
    _fly(ref, (950.0, 0.0), np.array([100.0, 0.0]), 9.5, 12.0)
    (j,) = ref.judgements
    assert j.engaged and 7 in ref.engaged
