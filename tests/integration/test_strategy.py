"""The paper's control strategy end to end on model (1) (kinematic backend)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from planners.allocation import TargetNow, VehicleNow, allocate, min_time_matrix
from planners.model import TYPE1, State
from sitl_bridge.report import summary, write_outputs
from sitl_bridge.runner import run
from sitl_bridge.scenario import load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[2]
# measured over every engagement this file checks (2026-12-16, all its tests run, kinematic: they
# repeat): spread at most 0.036 s (random scenario 1), so 0.05 stays (2x would widen it); miss
# at most 0.043 m (random scenario 6)
SPREAD_MAX_S = 0.05
MISS_MAX_M = 0.09


def check_engagements(result) -> None:
    for a in result.attempts:
        if a.engaged:
            assert a.spread_s is not None and a.spread_s <= SPREAD_MAX_S, a
            assert max(d for _, d in a.miss_m) <= MISS_MAX_M, a
            assert len(a.arrivals_s) == len(a.vehicles)


def engageable_ok(result, scenario) -> None:
    """Every target is engaged unless the faults left too few active vehicles for it."""
    n_active = len(scenario.vehicles) - len(result.faults)
    engaged = {a.target for a in result.attempts if a.engaged}
    for t in scenario.targets:
        if t.required <= n_active:
            assert t.id in engaged, (t, result.unengaged)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["example1", "example2", "example3"])
def test_examples_engage_every_target_simultaneously(name, tmp_path, sitl_run):
    scenario = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    flown = sitl_run(ROOT / "scenarios" / f"{name}.yaml")  # the plugin users get
    result = flown.run
    assert flown.max_spread_s <= SPREAD_MAX_S and flown.max_miss_m <= MISS_MAX_M
    engageable_ok(result, scenario)
    check_engagements(result)
    # the paper's order of magnitude for the total time (254.42 s, 290.11 s)
    assert result.total_time_s is None or 150.0 < result.total_time_s < 500.0
    out = write_outputs(result, tmp_path / name)
    data = json.loads((out / "summary.json").read_text())
    for key in (
        "scenario",
        "backend",
        "seed",
        "all_engaged",
        "total_time_s",
        "max_decision_compute_s",
        "engagements",
        "faults",
        "unengaged_targets",
    ):
        assert key in data
    e = data["engagements"][0]
    assert set(e) >= {
        "target",
        "vehicles",
        "assigned_at_s",
        "planned_arrival_s",
        "arrivals_s",
        "miss_m",
        "spread_s",
        "engaged",
    }
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header == "time_s,vehicle,x_m,y_m,altitude_m,heading_deg,speed_mps,state,target"
    assert (out / "trajectory.png").stat().st_size > 10_000


def random_scenario(rng: np.random.Generator, index: int) -> str:
    n_v = int(rng.integers(3, 13))
    n_t = int(rng.integers(2, 21))
    lines = [f"name: random{index}", f"seed: {index}", "vehicles:"]
    for i in range(n_v):
        typ = ("type1", "type2")[int(rng.integers(0, 2))]
        lines.append(
            f"  - {{id: {i + 1}, type: {typ}, x_m: {rng.uniform(-8000, 8000):.1f}, "
            f"y_m: {rng.uniform(-8000, 8000):.1f}, heading_deg: {rng.uniform(0, 360):.1f}, "
            f"speed_mps: {rng.uniform(121, 148):.1f}}}"
        )
    lines.append("targets:")
    for j in range(n_t):
        m = int(rng.integers(1, min(3, n_v) + 1))
        lines.append(
            f"  - {{id: {j + 1}, x_m: {rng.uniform(-15000, 15000):.1f}, "
            f"y_m: {rng.uniform(-15000, 15000):.1f}, required: {m}}}"
        )
    return "\n".join(lines) + "\n"


RANDOM = [random_scenario(np.random.default_rng(1000 + k), k) for k in range(20)]


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(RANDOM)))
def test_random_scenarios_all_engaged_with_small_spread(index):
    scenario = parse_scenario(RANDOM[index], f"random{index}")
    result = run(scenario)
    assert result.all_engaged, result.unengaged
    check_engagements(result)
    assert all(a.engaged for a in result.attempts)


def test_fig2_case_one_vehicle_left_to_loiter():
    """Section IV's Fig. 2: seven vehicles, four targets, three vehicles a target: two targets
    get three vehicles each, the seventh loiters at the target it reaches first."""
    rng = np.random.default_rng(7)
    vehicles = [
        VehicleNow(i + 1, TYPE1, State(*rng.uniform(-10000, 10000, 2), rng.uniform(-3, 3), 135.0))
        for i in range(7)
    ]
    targets = [TargetNow(j + 1, *rng.uniform(-15000, 15000, 2), 3) for j in range(4)]
    times = min_time_matrix(vehicles, targets)
    alloc = allocate(times, [v.vehicle for v in vehicles], targets)
    assert len(alloc.assignments) == 2
    assert all(len(a.vehicles) == 3 for a in alloc.assignments)
    assert len(alloc.loiter) == 1 and alloc.unallocated == ()
    ((vid, tid),) = alloc.loiter
    used = {v for a in alloc.assignments for v in a.vehicles}
    assert vid not in used
    remaining = [
        j for j, t in enumerate(targets) if t.target not in {a.target for a in alloc.assignments}
    ]
    i = vid - 1
    assert tid == targets[min(remaining, key=lambda j: times[i, j])].target
    # the first assignment is the target that can be engaged first (step 4)
    first = alloc.assignments[0]
    for jj in range(4):
        third = np.sort(times[:, jj])[2]
        assert first.time_s <= third + 1e-9


def _targets(*required: int) -> list[TargetNow]:
    return [TargetNow(j + 1, 0.0, 0.0, m) for j, m in enumerate(required)]


def test_step6_drops_targets_needing_more_vehicles_than_remain():
    # 3 vehicles; target 1 (m=2) is engaged first, leaving one vehicle: target 2 (m=2) is
    # dropped from the list and target 3 (m=1) is assigned to the last vehicle.
    times = np.array([[10.0, 50.0, 30.0], [11.0, 40.0, 35.0], [90.0, 60.0, 20.0]])
    alloc = allocate(times, [1, 2, 3], _targets(2, 2, 1))
    assert [(a.target, a.vehicles) for a in alloc.assignments] == [(1, (1, 2)), (3, (3,))]
    assert alloc.loiter == () and alloc.unallocated == ()


def test_step6_leftovers_loiter_at_the_target_they_reach_first():
    # after target 1 takes vehicles 1 and 2, vehicle 3 is alone and both remaining targets need
    # 2: it loiters at the one it reaches first (target 3)
    times = np.array([[10.0, 50.0, 30.0], [11.0, 40.0, 35.0], [90.0, 60.0, 20.0]])
    alloc = allocate(times, [1, 2, 3], _targets(2, 2, 2))
    assert [(a.target, a.vehicles) for a in alloc.assignments] == [(1, (1, 2))]
    assert alloc.loiter == ((3, 3),)
    assert alloc.assignments[0].time_s == 11.0  # the slowest member's time


def test_step4_engages_first_the_target_that_can_be_engaged_first():
    times = np.array([[100.0, 30.0], [100.0, 35.0], [5.0, 200.0]])
    alloc = allocate(times, [1, 2, 3], _targets(2, 2))
    assert alloc.assignments[0].target == 2 and alloc.assignments[0].vehicles == (1, 2)
    assert alloc.loiter == ((3, 1),)


SMALL = """
name: small
seed: 4
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 90, speed_mps: 135}
  - {id: 2, type: type1, x_m: 0, y_m: 3000, heading_deg: 90, speed_mps: 135}
  - {id: 3, type: type2, x_m: 0, y_m: -3000, heading_deg: 45, speed_mps: 130}
targets:
  - {id: 1, x_m: 12000, y_m: 2000, required: 2}
  - {id: 2, x_m: 6000, y_m: -9000, required: 2}
"""


@pytest.mark.slow
def test_cooperating_vehicle_failing_mid_flight_target_is_reallocated():
    base = parse_scenario(SMALL, "small")
    first = run(base)
    a0 = first.attempts[0]
    victim = a0.vehicles[0]
    t_fault = 0.5 * (a0.assigned_at_s + a0.planned_arrival_s)
    text = SMALL + f"faults:\n  - {{vehicle: {victim}, time_s: {t_fault}}}\n"
    result = run(parse_scenario(text, "small-fault"))
    assert result.faults == ((victim, pytest.approx(t_fault, abs=0.06)),)
    failed = [a for a in result.attempts if a.target == a0.target and not a.engaged]
    assert failed and f"vehicle {victim} lost" in failed[0].reason
    later = [a for a in result.attempts if a.target == a0.target and a.engaged]
    assert later, "the target is re-allocated and engaged by the remaining vehicles"
    assert victim not in later[0].vehicles
    assert later[0].assigned_at_s >= t_fault
    check_engagements(result)


def test_target_that_can_never_be_engaged_is_reported_and_the_run_ends():
    text = SMALL.replace("y_m: -9000, required: 2", "y_m: -9000, required: 4")
    result = run(parse_scenario(text, "impossible"))
    assert not result.all_engaged
    assert result.unengaged == ((2, "needs 4 vehicles, 3 active"),)
    assert result.end_time_s < 600.0  # ended by itself, long before max_time_s
    assert any(a.target == 1 and a.engaged for a in result.attempts)
    assert summary(result)["total_time_s"] is None


def test_target_unengageable_after_faults():
    text = SMALL + "faults:\n  - {vehicle: 3, time_s: 1.0}\n  - {vehicle: 2, time_s: 2.0}\n"
    result = run(parse_scenario(text, "faults"))
    assert {j for j, _ in result.unengaged} == {1, 2}
    assert all("1 active" in r for _, r in result.unengaged)


@pytest.mark.slow
def test_fault_probability_is_drawn_at_every_arrival_with_the_scenario_seed():
    doc = yaml.safe_load((ROOT / "scenarios" / "example1.yaml").read_text())
    for v in doc["vehicles"]:
        v["fault_probability"] = 0.5
    faults = []
    for seed in (11, 12):
        doc["seed"] = seed
        faults.append(run(parse_scenario(yaml.safe_dump(doc), "p")).faults)
    assert all(faults)  # p = 0.5 at every arrival: some vehicle fails
    assert faults[0] != faults[1]  # and the draws follow the seed


def _strip_timing(s: dict) -> dict:
    s = dict(s)
    for key in ("max_decision_compute_s", "wall_s"):
        s.pop(key)
    return s


@pytest.mark.slow
def test_same_scenario_and_seed_give_the_same_summary():
    scenario = load_scenario(ROOT / "scenarios" / "example1.yaml")
    a = _strip_timing(summary(run(scenario)))
    b = _strip_timing(summary(run(scenario)))
    assert a == b
    c = _strip_timing(summary(run(scenario.with_seed(99))))
    assert c["seed"] == 99


@pytest.mark.slow
def test_process_pool_gives_the_same_result_as_plain_map():
    from sitl_bridge.runner import worker_pool

    scenario = parse_scenario(SMALL, "small")
    plain = _strip_timing(summary(run(scenario)))
    with worker_pool(2) as (map_fn, n):
        pooled = _strip_timing(summary(run(scenario, map_fn=map_fn, parallel_tasks=n)))
    assert plain == pooled


@pytest.mark.slow
def test_decision_compute_time_is_measured():
    result = run(load_scenario(ROOT / "scenarios" / "example3.yaml"))
    assert result.decisions and all(d.compute_s > 0 for d in result.decisions)
    assert math.isfinite(result.max_decision_compute_s)
    first = result.decisions[0]
    assert len(first.assignments) == 5  # ten vehicles, two a target


@pytest.mark.slow
def test_paper_formulation_runs_and_reports_targets_it_cannot_turn_to():
    """The paper's formulation flies what it can; a target behind every vehicle is reported
    (the default formulation engages it), and the run ends by itself."""
    text = SMALL.replace("x_m: 6000, y_m: -9000", "x_m: -15000, y_m: 1000") + (
        "planner: {formulation: paper}\n"
    )
    paper = run(parse_scenario(text, "paper"))
    assert any(a.target == 1 and a.engaged for a in paper.attempts)
    assert dict(paper.unengaged) == {2: "no vehicle can reach it (paper formulation)"}
    assert paper.end_time_s < 300.0
    default = run(parse_scenario(text.replace("formulation: paper", "formulation: default"), "d"))
    assert default.all_engaged
    check_engagements(default)


@pytest.mark.slow
def test_a_vehicle_starting_on_its_target_comes_back_at_the_groups_time():
    """Found by a 60-scenario batch: a vehicle that starts inside the capture radius must not
    count that first pass as its arrival; it arrives with the group."""
    text = """name: on-target
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 90, speed_mps: 135}
  - {id: 2, type: type2, x_m: 0, y_m: 9000, heading_deg: 180, speed_mps: 130}
targets:
  - {id: 1, x_m: 30, y_m: 10, required: 2}
"""
    result = run(parse_scenario(text, "on-target"))
    assert result.all_engaged
    (a,) = result.attempts
    assert a.engaged and a.spread_s <= SPREAD_MAX_S
    assert min(t for _, t in a.arrivals_s) > 30.0  # not the pass at t = 0
    check_engagements(result)


@pytest.mark.slow
def test_leftover_vehicle_loiters_on_the_circle_at_minimum_speed():
    """Table II: allocated but not cooperating -> Problem 3 onto the loiter circle, then round
    it at v_min by feedback, until a re-allocation makes it cooperate."""
    text = """name: loiter
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 90, speed_mps: 135}
  - {id: 2, type: type1, x_m: 0, y_m: 2000, heading_deg: 90, speed_mps: 135}
  - {id: 3, type: type2, x_m: 26000, y_m: 24000, heading_deg: 0, speed_mps: 135}
targets:
  - {id: 1, x_m: 20000, y_m: 1000, required: 2}
  - {id: 2, x_m: 26000, y_m: 30000, required: 2}
"""
    result = run(parse_scenario(text, "loiter"))
    assert result.decisions[0].loiter == ((3, 2),)
    rows = [r for r in result.trajectory if r.vehicle == 3 and r.state == "loitering"]
    assert rows and rows[-1].time_s - rows[0].time_s > 60.0
    on_circle = [r for r in rows if r.time_s > rows[0].time_s + 60.0]
    dist = [math.hypot(r.x_m - 26000.0, r.y_m - 30000.0) for r in on_circle]
    assert max(abs(d - 1500.0) for d in dist) < 30.0
    assert on_circle[-1].speed_mps < 122.0  # v_min = 121 after the speed lag
    assert result.all_engaged  # and it cooperates on target 2 once target 1 is engaged
    check_engagements(result)


@pytest.mark.slow
def test_fault_at_time_zero_means_the_vehicle_never_takes_part():
    text = SMALL + "faults:\n  - {vehicle: 1, time_s: 0}\n"
    result = run(parse_scenario(text, "fault0"))
    assert result.faults == ((1, 0.0),)
    assert all(1 not in a.vehicles for a in result.attempts)
    assert all(1 not in d.unallocated for d in result.decisions)
    assert not any(a for a in result.attempts if not a.engaged)  # no doomed attempt


@pytest.mark.slow
def test_a_vehicle_failing_at_its_arrival_is_not_allocated_again():
    """Review finding: the fault drawn at an arrival used to reach the strategy only after it had
    already re-allocated that vehicle, recording a doomed attempt."""
    scenario = load_scenario(ROOT / "scenarios" / "example1.yaml")
    result = run(scenario)
    assert result.faults  # example1's seed makes vehicle 5 fail at an arrival
    for vid, t_fault in result.faults:
        later = [a for a in result.attempts if vid in a.vehicles and a.assigned_at_s >= t_fault]
        assert later == []
    assert all(a.engaged for a in result.attempts)


@pytest.mark.slow
def test_engagements_are_listed_in_order_of_assignment():
    result = run(load_scenario(ROOT / "scenarios" / "example1.yaml"))
    keys = [(a.assigned_at_s, a.target) for a in result.attempts]
    assert keys == sorted(keys)


def test_an_attempt_open_when_the_run_ends_is_recorded_as_failed():
    text = SMALL + "planner: {max_time_s: 30}\n"
    result = run(parse_scenario(text, "short"))
    assert result.end_time_s <= 30.0 + 1e-6
    open_at_end = [a for a in result.attempts if a.reason.startswith("the run ended")]
    assert open_at_end and not any(a.engaged for a in open_at_end)
    assert {j for j, _ in result.unengaged} == {1, 2}


def test_terminal_homing_goes_on_for_a_vehicle_running_late():
    """The group's time has come but the vehicle (slower than its model) is 100 m short with
    the target 10 degrees off its nose: it keeps homing to its pass (it used to stop at the
    group's time and fly the plan's last heading past the target). Far off, or with the target
    behind, it does not."""
    import math as m

    from planners import guidance
    from planners.model import TYPE1, State
    from planners.strategy import StrategyConfig

    cfg = StrategyConfig()
    st = State(0.0, 0.0, 0.0, 135.0)
    ahead = (100.0 * m.cos(m.radians(10)), 100.0 * m.sin(m.radians(10)))
    heading = guidance.terminal_homing(st, TYPE1, ahead, -0.3, cfg)
    assert heading is not None and heading > 0.0  # turning towards it (left, +theta)
    assert guidance.terminal_homing(st, TYPE1, (5000.0, 100.0), -0.3, cfg) is None
    assert guidance.terminal_homing(st, TYPE1, (-100.0, 0.0), -0.3, cfg) is None
    assert guidance.terminal_homing(st, TYPE1, ahead, cfg.terminal_s + 0.5, cfg) is None
