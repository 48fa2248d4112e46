"""Planners: model (1), Dubins paths and the three time-optimal control problems."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import pose_target_pairs, reference_min_time

from planners import cptd
from planners.dubins import cs_to_circle, min_time_lower_bound_s, shortest_to_point
from planners.model import (
    TYPE1,
    TYPE2,
    RatePlan,
    State,
    compass_deg_to_theta,
    propagate_piece,
    resimulate,
    simulate,
    theta_to_compass_deg,
    wrap_pi,
)


def random_pairs(n: int, seed: int) -> list[tuple[State, tuple[float, float], object]]:
    """Seeded pose-target pairs 2-40 km apart at all bearings, both vehicle types."""
    rng = np.random.default_rng(seed)
    pairs = []
    for i in range(n):
        vt = (TYPE1, TYPE2)[i % 2]
        dist = rng.uniform(2000.0, 40000.0)
        bearing = rng.uniform(-math.pi, math.pi)
        state = State(
            rng.uniform(-5000, 5000),
            rng.uniform(-5000, 5000),
            rng.uniform(-math.pi, math.pi),
            rng.uniform(vt.v_min_mps, vt.v_max_mps),
        )
        target = (state.x_m + dist * math.cos(bearing), state.y_m + dist * math.sin(bearing))
        pairs.append((state, target, vt))
    return pairs


PAIRS = random_pairs(50, seed=2026)


def closest_approach(ts: np.ndarray, xs: np.ndarray, point: tuple[float, float]):
    d = np.hypot(xs[:, 0] - point[0], xs[:, 1] - point[1])
    k = int(np.argmin(d))
    return float(ts[k]), float(d[k])


# --------------------------------------------------------------------------- model


def test_heading_conversion_round_trip_and_convention():
    assert compass_deg_to_theta(0.0) == pytest.approx(math.pi / 2)  # north is +y
    assert compass_deg_to_theta(90.0) == pytest.approx(0.0)  # east is +x
    for h in (0.0, 45.0, 179.0, 270.0, 359.5):
        assert theta_to_compass_deg(compass_deg_to_theta(h)) == pytest.approx(h)


@pytest.mark.slow
def test_exact_piece_matches_fine_rk4():
    rng = np.random.default_rng(7)
    for _ in range(20):
        start = State(0.0, 0.0, rng.uniform(-3, 3), rng.uniform(121, 148))
        omega = rng.uniform(-1, 1) * TYPE2.turn_rate_max_rps
        if rng.uniform() < 0.2:
            omega = 0.0
        v_bar = rng.uniform(121, 148)
        tau = rng.uniform(0.5, 80.0)
        plan = RatePlan(0.0, (omega,), (v_bar,), (tau,))
        exact = plan.final_state(start, TYPE2)
        _, xs = resimulate(plan, start, TYPE2, dt_s=0.01)
        assert math.hypot(exact.x_m - xs[-1, 0], exact.y_m - xs[-1, 1]) < 1e-3
        assert exact.theta_rad == pytest.approx(xs[-1, 2], abs=1e-9)
        assert exact.speed_mps == pytest.approx(xs[-1, 3], abs=1e-9)


def test_exact_piece_has_no_singularity_at_zero_rate():
    x, y, th, v = propagate_piece(0.0, 0.0, 0.0, 130.0, 0.0, 130.0, 10.0, 0.21)
    assert (x, y, th, v) == pytest.approx((1300.0, 0.0, 0.0, 130.0))
    x2, _, _, _ = propagate_piece(0.0, 0.0, 0.0, 130.0, 1e-9, 130.0, 10.0, 0.21)
    assert x2 == pytest.approx(1300.0)


def test_model_saturates_turn_rate_and_speed():
    start = State(0.0, 0.0, 0.0, 130.0)
    ts, xs = simulate(start, TYPE1, lambda t, x: (x[2] + 3.0, 500.0), 5.0, 0.01)
    rates = np.diff(xs[:, 2]) / np.diff(ts)
    assert rates.max() <= TYPE1.turn_rate_max_rps + 1e-9
    assert xs[:, 3].max() <= TYPE1.v_max_mps + 1e-9


# --------------------------------------------------------------------------- Dubins


def test_dubins_straight_ahead_and_known_cases():
    r = 400.0
    path = shortest_to_point(0.0, 0.0, 0.0, r, 5000.0, 0.0)
    assert path.length_m == pytest.approx(5000.0)
    # point abeam at distance r on the left: a quarter circle
    path = shortest_to_point(0.0, 0.0, 0.0, r, r, r)
    assert path.length_m == pytest.approx(0.5 * math.pi * r)
    assert path.word in ("L", "LS")
    # point behind, far: turn about half a circle then straight
    path = shortest_to_point(0.0, 0.0, 0.0, r, -10000.0, 0.0)
    assert 10000.0 < path.length_m < 10000.0 + math.pi * r + 2 * r
    # point inside the turning circle needs two turns (CC)
    path = shortest_to_point(0.0, 0.0, 0.0, r, 0.0, 300.0)
    assert path.word in ("RL", "LR")


def test_dubins_never_shorter_than_straight_line_and_cs_tangent_is_tangent():
    rng = np.random.default_rng(3)
    for _ in range(100):
        th = rng.uniform(-math.pi, math.pi)
        tx, ty = rng.uniform(-3000, 3000, 2)
        path = shortest_to_point(0.0, 0.0, th, 400.0, tx, ty)
        assert path.length_m >= math.hypot(tx, ty) - 1e-6
    # a CS path to a circle ends on the circle moving tangentially
    for turn in (1, -1):
        for circ in (1, -1):
            p = cs_to_circle(0.0, 0.0, 0.3, 400.0, turn, 8000.0, 3000.0, 1500.0, circ)
            plan = RatePlan(
                0.0,
                (turn * 148.0 / 400.0, 0.0),
                (148.0, 148.0),
                (p.segments[0][2] / 148.0, p.segments[1][2] / 148.0),
            )
            end = plan.final_state(State(0.0, 0.0, 0.3, 148.0), TYPE1)
            dx, dy = end.x_m - 8000.0, end.y_m - 3000.0
            assert math.hypot(dx, dy) == pytest.approx(1500.0, abs=1e-6)
            tangent = math.atan2(dy, dx) + circ * math.pi / 2
            assert abs(wrap_pi(end.theta_rad - tangent)) < 1e-9


# --------------------------------------------------------------------------- Problem 1


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(PAIRS)))
def test_problem1_default_is_optimal_and_above_dubins_bound(index):
    state, target, vt = PAIRS[index]
    sol = cptd.solve_problem1(state, target, vt)
    assert sol.status == "optimal"
    bound = min_time_lower_bound_s(
        state.x_m, state.y_m, state.theta_rad, *target,
        vt.v_min_mps, vt.v_max_mps, vt.turn_rate_max_rps,
    )  # fmt: skip
    assert sol.time_s >= bound
    ref = reference_min_time(state, target, vt, n=240)
    assert math.isfinite(ref)
    assert abs(sol.time_s - ref) <= 2e-5 * ref  # measured 8.7e-6 of ref at most (2026-12-16)
    # re-simulated with a fine fixed step, the controls reach the target; measured over the 50
    # pairs (2026-12-16, this test): miss 1.1e-8 m, |t_hit - T| 7e-15 s, so the bounds are a
    # floating-point floor of 1e-6 rather than 2x
    ts, xs = resimulate(sol.plan, state, vt, dt_s=0.01)
    t_hit, miss = closest_approach(ts, xs, target)
    assert miss <= 1e-6
    assert t_hit == pytest.approx(sol.time_s, abs=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("index", range(0, len(PAIRS), 5))
def test_problem1_nlp_alone_matches_closed_form(index):
    """The CPTD NLP without the closed-form shortcut reaches the same optimum."""
    state, target, vt = PAIRS[index]
    closed = cptd.solve_problem1(state, target, vt)
    nlp = cptd.solve_problem1(state, target, vt, use_closed_form=False)
    assert nlp.status == "optimal" and nlp.method == "nlp"
    assert nlp.time_s == pytest.approx(closed.time_s, rel=1e-8)  # measured 1.6e-9 (2026-12-16)
    ts, xs = resimulate(nlp.plan, state, vt, dt_s=0.01)
    assert closest_approach(ts, xs, target)[1] <= 0.02  # measured 0.0095 m (2026-12-16)


@pytest.mark.slow
@pytest.mark.parametrize(
    "target", [(600.0, 250.0), (-1500.0, 100.0), (0.0, 300.0), (200.0, -2500.0)]
)
def test_problem1_near_targets(target):
    """Targets near or inside the turning circle (the CC family, slowing to turn tighter)."""
    state = State(0.0, 0.0, 0.0, 140.0)
    sol = cptd.solve_problem1(state, target, TYPE1)
    assert sol.ok
    bound = min_time_lower_bound_s(0.0, 0.0, 0.0, *target, 121.0, 148.0, TYPE1.turn_rate_max_rps)
    assert sol.time_s >= bound
    ref = reference_min_time(state, target, TYPE1, n=240)
    assert sol.time_s <= ref * 1.005
    ts, xs = resimulate(sol.plan, state, TYPE1)
    assert closest_approach(ts, xs, target)[1] <= 1e-6  # measured 1.0e-7 m (2026-12-16); a floor


def near_pairs(n: int, seed: int):
    """Targets 150 m - 3 km away at all bearings: near and inside the turning circles."""
    return pose_target_pairs(n, seed, 150.0, 3000.0)


@pytest.mark.slow
@pytest.mark.parametrize("index", range(20))
def test_problem1_near_random_targets_within_half_percent_of_reference(index):
    """Found in review: the closed form once accepted turning the long way to a target beside
    the vehicle (21.03 s where 12.13 s flies); near targets now go to the NLP."""
    state, target, vt = near_pairs(20, 314)[index]
    sol = cptd.solve_problem1(state, target, vt)
    assert sol.ok
    ref = reference_min_time(state, target, vt, n=240)
    assert sol.time_s <= ref * 1.005
    ts, xs = resimulate(sol.plan, state, vt)
    assert closest_approach(ts, xs, target)[1] <= 5.0


@pytest.mark.slow
def test_problem1_without_ipopt_spare_starts_change_no_answer():
    """Issue 16: the (0.1, 0.6) turn-back starts (q16) and the turn-away-then-back starts of
    ``_problem1_starts`` (c17) are polished only where no other start verifies or the best
    that does is far above the Dubins bound. On seeded pairs the closed form does not settle,
    the answers are those of polishing every start, and they re-simulate onto the target."""
    from planners import problem1

    pairs = [p for p in near_pairs(60, 1616) if not bool(cptd.closed_form_min_time(
        p[0].x_m, p[0].y_m, p[0].theta_rad, p[0].speed_mps, *p[1], p[2]).valid)][:10]  # fmt: skip
    assert len(pairs) == 10
    misses = []
    for state, target, vt in pairs:
        sol = cptd.solve_problem1(state, target, vt, ipopt=False)
        starts = problem1._problem1_starts(state, target, vt)
        starts += problem1._turn_back_starts(state, target, vt)
        every = problem1.min_time_without_ipopt(1, state, target, vt, starts)
        assert sol.method == every.method and sol.ok
        assert sol.time_s == pytest.approx(every.time_s, rel=1e-12)
        ts, xs = resimulate(sol.plan, state, vt)
        misses.append(closest_approach(ts, xs, target)[1])
    assert max(misses) <= 5e-4  # measured 2.2e-4 m (16 pairs)


# Found on 800 seeded close pairs: the only ones where a turn-away-then-back start of
# _problem1_starts gave the fastest answer (the best verified optimum of the other starts
# 1.75-3.2 times the Dubins bound, where theirs is 1.17-1.18 times)
TURN_AWAY_WINS = [  # (theta, speed, target x, target y), from (0, 0); exact (their basins are
    # narrow: rounded to 0.01 m, the first one's other starts find 7.43 s, not 10.82 s)
    ((0.051347912395337314, 134.70550867416082, 243.84977529847563, -673.1314906257738), TYPE1),
    ((1.9517437923322172, 127.88552715905575, -711.0560085775192, -173.66054753900633), TYPE2),
    ((0.2130286902329206, 132.52107696687858, 281.46348692153913, -682.9809003342175), TYPE1),
]


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(TURN_AWAY_WINS)))
def test_problem1_without_ipopt_runs_the_spare_starts_far_above_the_bound(index):
    """Issue 16 (c17): where the best of the starts that are not spare is more than
    SPARE_BOUND_RATIO times the Dubins bound, the spare starts run too, and here one of them
    gives the fastest answer by far."""
    from planners import problem1
    from planners.dubins import min_time_lower_bound_s

    (theta, speed, tx, ty), vt = TURN_AWAY_WINS[index]
    state, target = State(0.0, 0.0, theta, speed), (tx, ty)
    sol = cptd.solve_problem1(state, target, vt, ipopt=False)
    marked = problem1._problem1_starts_marked(state, target, vt)
    back = problem1._turn_back_starts(state, target, vt)
    spare = [away for _, away in marked] + problem1._turn_back_spare(0, len(back))
    starts = [z for z, _ in marked] + back
    kept = [z for z, sp in zip(starts, spare, strict=True) if not sp]
    others = problem1.min_time_without_ipopt(1, state, target, vt, kept)  # no spare start
    every = problem1.min_time_without_ipopt(1, state, target, vt, starts)
    bound = min_time_lower_bound_s(state.x_m, state.y_m, state.theta_rad, *target,
                                   vt.v_min_mps, vt.v_max_mps, vt.turn_rate_max_rps)  # fmt: skip
    assert sol.ok and sol.time_s == pytest.approx(every.time_s, rel=1e-12)
    # without the spare starts, a start feasible as it is (not shown optimal) is the answer,
    # while the best verified optimum is far above the bound
    assert others.time_s > 1.01 * sol.time_s  # measured 1.023-1.027 times
    assert bound < sol.time_s
    ts, xs = resimulate(sol.plan, state, vt)
    assert closest_approach(ts, xs, target)[1] <= 5e-4


def test_problem1_reported_case_turns_the_short_way():
    from planners.model import compass_deg_to_theta

    state = State(0.0, 0.0, compass_deg_to_theta(274.0), 135.0)
    sol = cptd.solve_problem1(state, (-146.0, -632.0), TYPE1)
    assert sol.ok and sol.time_s < 12.5


def test_batch_closed_form_equals_single_calls():
    states = [p[0] for p in PAIRS[:10] if p[2] is TYPE1]
    targets = [p[1] for p in PAIRS[:10]]
    x0 = np.array([s.x_m for s in states])[:, None]
    y0 = np.array([s.y_m for s in states])[:, None]
    th = np.array([s.theta_rad for s in states])[:, None]
    v0 = np.array([s.speed_mps for s in states])[:, None]
    tx = np.array([t[0] for t in targets])[None, :]
    ty = np.array([t[1] for t in targets])[None, :]
    cf = cptd.closed_form_min_time(x0, y0, th, v0, tx, ty, TYPE1)
    assert cf.time_s.shape == (len(states), len(targets))
    for i, s in enumerate(states):
        for j, t in enumerate(targets):
            single = cptd.solve_problem1(s, t, TYPE1)
            if cf.valid[i, j]:
                assert cf.time_s[i, j] == pytest.approx(single.time_s, rel=1e-9)


# --------------------------------------------------------------------------- Problem 2


@pytest.mark.slow
@pytest.mark.parametrize("index", range(0, len(PAIRS), 3))
def test_problem2_arrives_at_the_given_time(index):
    state, target, vt = PAIRS[index]
    p1 = cptd.solve_problem1(state, target, vt)
    T = 1.1 * p1.time_s
    sol = cptd.solve_problem2(state, target, vt, T, min_time=p1)
    assert sol.status == "optimal"
    assert sol.energy is not None and sol.energy > 0
    ts, xs = resimulate(sol.plan, state, vt, dt_s=0.01)
    t_hit, miss = closest_approach(ts, xs, target)
    assert miss <= 0.0002  # measured at most 8.7e-6 m (answers are verified to 0.1 mm)
    assert abs(t_hit - T) <= 0.05  # measured 0 (the resimulation's point at T)


@pytest.mark.slow
def test_problem2_long_delay_and_warm_start():
    state, target, vt = PAIRS[1]
    p1 = cptd.solve_problem1(state, target, vt)
    T = 1.6 * p1.time_s  # slowing to v_min is not enough: needs a detour
    sol = cptd.solve_problem2(state, target, vt, T)
    assert sol.ok
    ts, xs = resimulate(sol.plan, state, vt)
    t_hit, miss = closest_approach(ts, xs, target)
    assert miss <= 0.0002 and abs(t_hit - T) <= 0.05  # measured 7.6e-6 m and 0 s
    # replan 10 s later from the plan's own state, warm-started from it: same arrival time
    _ts10, xs10 = resimulate(RatePlan(0.0, *_truncate(sol.plan, 10.0)), state, vt)
    mid = State(*xs10[-1])
    again = cptd.solve_problem2(mid, target, vt, T - 10.0, t0_s=10.0, warm=sol.plan)
    assert again.ok
    ts2, xs2 = resimulate(again.plan, mid, vt)
    t_hit2, miss2 = closest_approach(ts2, xs2, target)
    assert miss2 <= 0.0002 and abs(t_hit2 - T) <= 0.05  # measured 5.5e-5 m and 0 s


def _truncate(plan: RatePlan, t_s: float):
    om, vb, tau, left = [], [], [], t_s
    for o, v, d in zip(plan.omega_rps, plan.v_bar_mps, plan.tau_s, strict=True):
        if left <= 0:
            break
        om.append(o)
        vb.append(v)
        tau.append(min(d, left))
        left -= d
    return tuple(om), tuple(vb), tuple(tau)


@pytest.mark.parametrize("formulation", ["default", "paper"])
def test_problem2_below_minimum_time_is_infeasible(formulation):
    state, target, vt = PAIRS[4]
    p1 = cptd.solve_problem1(state, target, vt)
    sol = cptd.solve_problem2(state, target, vt, 0.95 * p1.time_s, formulation)
    assert sol.status == "infeasible"
    assert sol.time_s is None and sol.plan is None


# --------------------------------------------------------------------------- Problem 3


@pytest.mark.slow
@pytest.mark.parametrize("index", range(0, len(PAIRS), 4))
@pytest.mark.parametrize("circulation", [1, -1])
def test_problem3_reaches_circle_tangentially(index, circulation):
    state, center, vt = PAIRS[index]
    dist = math.hypot(state.x_m - center[0], state.y_m - center[1])
    radius = min(1500.0, 0.5 * dist)
    sol = cptd.solve_problem3(state, center, radius, vt, circulation)
    assert sol.status == "optimal" and sol.circulation == circulation
    assert sol.time_s >= (dist - radius) / vt.v_max_mps
    _ts, xs = resimulate(sol.plan, state, vt, dt_s=0.01)
    end = xs[-1]
    dx, dy = end[0] - center[0], end[1] - center[1]
    # Measured on these 26 cases (issue 16, q16): at most 1.4e-08 m off the circle and 1.7e-09
    # deg off the tangent (were bounded by 5 m and 2 deg). Tightened to twice Newton's own
    # stopping tolerance on the terminal residuals (newton.FEAS_TOL, 0.1 mm), not to the
    # measurement: a converged answer may legitimately sit anywhere within it.
    assert abs(math.hypot(dx, dy) - radius) <= 2e-4
    tangent = math.atan2(dy, dx) + circulation * math.pi / 2
    assert abs(math.degrees(wrap_pi(end[2] - tangent))) <= 1e-3


@pytest.mark.slow
def test_problem3_auto_direction_equals_the_faster_single_circulation():
    """Issue 16 (q16): with circulation 0 both circulations' families come from one compiled
    extremal call (with the extremal toward the centre); over seeded vehicles 0.3-12 km from
    circles of 800-3,000 m the answer is exactly the faster of the two circulations solved
    alone, and it re-simulates onto the circle."""
    rng = np.random.default_rng(1616)
    errors = []
    for k in range(10):
        vt = (TYPE1, TYPE2)[k % 2]
        dist = float(np.exp(rng.uniform(math.log(300.0), math.log(12000.0))))
        bearing = rng.uniform(-math.pi, math.pi)
        state = State(dist * math.cos(bearing), dist * math.sin(bearing),
                      rng.uniform(-math.pi, math.pi), rng.uniform(121.0, 148.0))  # fmt: skip
        radius = float(rng.uniform(800.0, 3000.0))
        auto = cptd.solve_problem3(state, (0.0, 0.0), radius, vt, 0, ipopt=False)
        alone = [cptd.solve_problem3(state, (0.0, 0.0), radius, vt, c, ipopt=False)
                 for c in (1, -1)]  # fmt: skip
        best = min((s for s in alone if s.ok), key=lambda s: s.time_s, default=None)
        if best is None:
            assert not auto.ok
            continue
        assert auto.ok and auto.time_s == best.time_s and auto.circulation == best.circulation
        _ts, xs = resimulate(auto.plan, state, vt)
        end = xs[-1]
        errors.append(abs(math.hypot(end[0], end[1]) - radius))
    assert max(errors) <= 2e-4  # measured 1.5e-6 m; twice Newton's tolerance (FEAS_TOL, 0.1 mm)


def test_problem3_auto_direction_is_the_faster():
    state, center, vt = PAIRS[2]
    both = [cptd.solve_problem3(state, center, 1500.0, vt, c) for c in (1, -1)]
    auto = cptd.solve_problem3(state, center, 1500.0, vt, 0)
    assert auto.time_s == pytest.approx(min(s.time_s for s in both))


# --------------------------------------------------------------------------- paper formulation


@pytest.mark.slow
def test_paper_formulation_solves_small_turns_and_resimulates():
    state = State(0.0, 0.0, 0.0, 140.0)
    target = (20000.0, 3000.0)
    sol = cptd.solve_problem1(state, target, TYPE1, "paper")
    assert sol.status == "optimal" and sol.formulation == "paper"
    default = cptd.solve_problem1(state, target, TYPE1)
    assert sol.time_s >= default.time_s * (1 - 1e-6)
    ts, xs = resimulate(sol.plan, state, TYPE1, dt_s=0.01)
    assert closest_approach(ts, xs, target)[1] <= 5.0
    # constraint (3) holds along the re-simulation
    rates = np.diff(xs[:, 2]) / np.diff(ts)
    assert np.abs(rates).max() <= TYPE1.turn_rate_max_rps * (1 + 1e-6)


def test_paper_formulation_cannot_turn_around():
    """With piecewise-constant heading commands n_p = 5 caps the turn near 100 deg: a target
    behind fails (an answer, not a wrong time); the default formulation solves it."""
    state = State(0.0, 0.0, 0.0, 140.0)
    target = (-15000.0, 500.0)
    sol = cptd.solve_problem1(state, target, TYPE1, "paper")
    assert sol.status == "failed" and sol.time_s is None
    assert cptd.solve_problem1(state, target, TYPE1).ok


def test_unknown_formulation_is_an_error():
    with pytest.raises(ValueError, match="formulation"):
        cptd.solve_problem1(State(0, 0, 0, 130), (1000.0, 0.0), TYPE1, "magic")
