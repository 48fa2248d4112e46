"""The schedule-search allocation policy (`planner.allocation: schedule-search`) and the abstract
engagement model of planners/schedule.py it is scored in."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from planners import schedule
from planners.allocation import TargetNow, VehicleNow, allocate, min_time_matrix
from planners.model import TYPE1, TYPE2, State
from sitl_bridge.runner import run
from sitl_bridge.scenario import ScenarioError, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[2]


def small_instance(rng: np.random.Generator, n_v=(3, 7), n_t=(2, 6), m=(1, 3)):
    """As benchmarks/bench_allocation.py draws them."""
    nv = int(rng.integers(n_v[0], n_v[1] + 1))
    nt = int(rng.integers(n_t[0], n_t[1] + 1))
    vehicles = [
        VehicleNow(
            i + 1,
            (TYPE1, TYPE2)[int(rng.integers(0, 2))],
            State(
                rng.uniform(-6000, 6000),
                rng.uniform(-6000, 6000),
                rng.uniform(-math.pi, math.pi),
                135.0,
            ),
        )
        for i in range(nv)
    ]
    targets = [
        TargetNow(j + 1, rng.uniform(-12000, 12000), rng.uniform(-12000, 12000),
                  int(rng.integers(m[0], min(m[1], nv) + 1)))
        for j in range(nt)
    ]  # fmt: skip
    times, pieces = min_time_matrix(vehicles, targets, with_plans=True)
    heads = schedule.arrival_headings(vehicles, pieces, times, targets)
    model = schedule.model_from_matrix(
        times, heads, [(v.vehicle, v.vtype) for v in vehicles], targets
    )
    return model, times, vehicles, targets


def brute_force_total(model: schedule.Model) -> float:
    """Every schedule: every order of the targets and every group for each, decoded in the
    model (independent of the branch and bound)."""
    n, req = model.n, model.required
    groups = [list(itertools.combinations(range(n), m)) for m in req]
    best = math.inf
    for order in itertools.permutations(range(len(req))):
        for choice in itertools.product(*(groups[j] for j in order)):
            best = min(best, model.total_s(tuple(zip(order, choice, strict=True))))
    return best


def test_dubins_leg_matches_problem1_at_v_max_far_from_the_target():
    from planners import cptd

    rng = np.random.default_rng(3)
    for k in range(20):
        vt = (TYPE1, TYPE2)[k % 2]
        st = State(0.0, 0.0, rng.uniform(-math.pi, math.pi), vt.v_max_mps)
        tx, ty = rng.uniform(-9000, 9000, 2)
        if math.hypot(tx, ty) < 3000:
            continue
        sol = cptd.solve_problem1(st, (tx, ty), vt)
        t, h = schedule.dubins_leg(0.0, 0.0, st.theta_rad, vt.v_max_mps,
                                   vt.turn_rate_max_rps, tx, ty)  # fmt: skip
        end = sol.plan.final_state(st, vt)
        # measured 1.9e-4 and 1.4e-3 rad at most (2026-12-16, this test)
        assert t == pytest.approx(sol.time_s, rel=4e-4)
        assert abs((end.theta_rad - h + math.pi) % (2 * math.pi) - math.pi) < 3e-3


def test_the_greedy_in_the_model_starts_as_the_papers_allocate():
    rng = np.random.default_rng(11)
    for _ in range(10):
        model, times, vehicles, targets = small_instance(rng)
        plan = schedule.greedy_plan(model)
        wave = schedule.first_wave(model, plan, range(model.n))
        alloc = allocate(times, [v.vehicle for v in vehicles], targets)
        assert {(a.target, a.vehicles) for a in wave.assignments} == {
            (a.target, a.vehicles) for a in alloc.assignments
        }
        for a in wave.assignments:
            assert a.time_s == pytest.approx(max(a.member_times_s))


def test_optimal_plan_matches_brute_force_on_3x3():
    rng = np.random.default_rng(5)
    for _ in range(15):
        model, *_ = small_instance(rng, (3, 3), (3, 3), (1, 3))
        total, plan = schedule.optimal_plan(model)
        assert total == pytest.approx(brute_force_total(model), abs=1e-9)
        assert model.total_s(plan) == pytest.approx(total, abs=1e-9)


def test_schedule_search_equals_the_exhaustive_optimum_on_3x3():
    rng = np.random.default_rng(9)
    for _ in range(15):
        model, *_ = small_instance(rng, (3, 3), (3, 3), (1, 3))
        best = brute_force_total(model)
        plan = schedule.search_plan(model)
        assert model.total_s(plan) == pytest.approx(best, abs=1e-6)


@pytest.mark.slow
def test_schedule_search_is_never_worse_than_the_greedy_on_100_instances():
    rng = np.random.default_rng(7)
    better = 0
    for _ in range(100):
        model, *_ = small_instance(rng)
        g = model.total_s(schedule.greedy_plan(model))
        plan = schedule.search_plan(model)
        s = model.total_s(plan)
        assert s <= g + 1e-9
        assert sorted(j for j, _ in plan) == list(range(len(model.targets)))  # all covered
        for j, members in plan:
            assert len(set(members)) == model.required[j]
        better += s < g - 1e-6
    assert better >= 50  # measured: 79 of 100 strictly better


class _CutAfter(schedule.Deadline):
    """A deadline that passes after ``k`` checks, to cut the search at every stage in turn
    (the real clock cannot be made to pass at a chosen point)."""

    def __init__(self, k: int) -> None:
        super().__init__(math.inf)
        self.k = k
        self.checks = 0

    def __call__(self) -> bool:
        self.checks += 1
        self.hit = self.hit or self.checks > self.k
        return self.hit


def test_a_passed_deadline_gives_the_greedys_schedule():
    rng = np.random.default_rng(13)
    for _ in range(5):
        model, *_ = small_instance(rng)
        passed = schedule.Deadline(0.0)  # CPU time 0 is long past
        plan = schedule.search_plan(model, deadline=passed)
        assert passed.hit
        assert plan == schedule.greedy_plan(model)
    memory = schedule.ScheduleSearch(budget_s=0.0)
    model, *_ = small_instance(rng)
    assert memory.plan(model) == schedule.greedy_plan(model)
    assert (memory.decisions, memory.deadline_hits) == (1, 1)


def test_a_deadline_at_any_point_of_the_search_is_never_worse_than_the_greedy():
    rng = np.random.default_rng(17)
    for _ in range(6):
        model, *_ = small_instance(rng, (5, 7), (4, 6))
        g = model.total_s(schedule.greedy_plan(model))
        full = model.total_s(schedule.search_plan(model))
        totals = []
        for k in (0, 1, 2, 5, 20, 100, 1000):
            cut = _CutAfter(k)
            plan = schedule.search_plan(model, deadline=cut)
            assert sorted(j for j, _ in plan) == list(range(len(model.targets)))
            totals.append(model.total_s(plan))
            assert totals[-1] <= g + 1e-9
        assert totals[0] == pytest.approx(g)  # cut at once: the greedy's
        # a generous deadline (an hour of CPU) cuts nothing: the legs budget ends the search
        assert model.total_s(
            schedule.search_plan(model, deadline=schedule.Deadline(time.process_time() + 3600))
        ) == pytest.approx(full)


def test_a_decision_out_of_budget_commits_what_the_papers_allocate_does():
    rng = np.random.default_rng(19)
    for _ in range(5):
        model, times, vehicles, targets = small_instance(rng)
        memory = schedule.ScheduleSearch(budget_s=0.0)  # past its deadline at once
        got = schedule.allocate_by_search(
            times, np.array(model.first_h), [(v.vehicle, v.vtype) for v in vehicles], targets,
            memory=memory,
        )  # fmt: skip
        paper = allocate(times, [v.vehicle for v in vehicles], targets)
        assert {(a.target, a.vehicles) for a in got.assignments} == {
            (a.target, a.vehicles) for a in paper.assignments
        }
        assert memory.deadline_hits == memory.decisions == 1


def test_the_budget_is_the_issues_at_10x15_and_within_it_at_30x40():
    assert schedule.budget_s(10, 15) == pytest.approx(0.010)
    assert schedule.budget_s(30, 40) <= 0.100
    assert schedule.budget_s(3, 2) == pytest.approx(schedule.MIN_BUDGET_S)


def test_first_wave_commits_only_free_vehicles_and_loiters_the_waiting():
    # vehicle 10 is busy (free in 50 s, at target 1's place); vehicles 11 and 12 are free now
    targets = [TargetNow(1, 0.0, 0.0, 1), TargetNow(2, 9000.0, 0.0, 2), TargetNow(3, 0, 9000, 1)]
    times = np.array([[60.0, 40.0, 80.0], [70.0, 45.0, 30.0]])
    model = schedule.model_from_matrix(
        times, np.zeros((2, 3)), [(11, TYPE1), (12, TYPE1)], targets,
        busy=[(10, TYPE1, 50.0, 0.0, 0.0, 0.0)],
    )  # fmt: skip
    # 10 engages target 1 again, then joins 11 at target 2; 12 goes to target 3
    plan = ((0, (2,)), (1, (0, 2)), (2, (1,)))
    alloc = schedule.first_wave(model, plan, [0, 1])
    assert [(a.target, a.vehicles, a.time_s) for a in alloc.assignments] == [(3, (12,), 30.0)]
    assert alloc.loiter == ((11, 2),)  # waits for the busy vehicle 10, at the target
    ts = model.times(plan)
    assert ts[0] == pytest.approx(50.0)  # already there when free: a leg of 0 s
    assert ts[1] == pytest.approx(50.0 + schedule.dubins_leg(0, 0, 0.0, TYPE1.v_max_mps,
                                  TYPE1.turn_rate_max_rps, 9000.0, 0.0)[0])  # fmt: skip


def test_allocation_key_is_validated_with_a_hint():
    base = "name: t\nvehicles:\n  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 0, speed_mps: 130}\ntargets:\n  - {id: 1, x_m: 9000, y_m: 0}\n"  # noqa: E501
    assert parse_scenario(base, "f.yaml").planner.allocation == "paper"  # the default
    sc = parse_scenario(base + "planner: {allocation: schedule-search}\n", "f.yaml")
    assert sc.planner.allocation == "schedule-search"
    with pytest.raises(ScenarioError) as info:
        parse_scenario(base + "planner: {allocation: schedule-serch}\n", "f.yaml")
    assert info.value.key_path == "planner.allocation"
    assert "did you mean 'schedule-search'?" in info.value.reason
    assert "allowed: paper, schedule-search" in info.value.reason
    for bad in ("3", "''", "[paper]"):
        with pytest.raises(ScenarioError) as info:
            parse_scenario(base + f"planner: {{allocation: {bad}}}\n", "f.yaml")
        assert info.value.key_path == "planner.allocation"
    with pytest.raises(ScenarioError) as info:
        parse_scenario(base + "planner: {alocation: paper}\n", "f.yaml")
    assert "did you mean 'allocation'?" in info.value.reason


def test_cli_reports_a_bad_allocation_as_one_line(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(
        "name: t\nvehicles:\n  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 0, "
        "speed_mps: 130}\ntargets:\n  - {id: 1, x_m: 9000, y_m: 0}\nplanner: {allocation: best}\n"
    )
    out = subprocess.run(
        [sys.executable, "-m", "sitl_bridge.cli", "run", str(f), "--out", str(tmp_path / "o")],
        capture_output=True, text=True, cwd=ROOT, check=False,
    )  # fmt: skip
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1].startswith(f"error: {f}: planner.allocation: ")
    assert not (tmp_path / "o").exists()


def _engageable_ok(result, scenario) -> None:
    """Every target is engaged unless the faults left too few active vehicles for it."""
    n_active = len(scenario.vehicles) - len(result.faults)
    engaged = {a.target for a in result.attempts if a.engaged}
    for t in scenario.targets:
        if t.required <= n_active:
            assert t.id in engaged, (t, result.unengaged)
    for a in result.attempts:
        if a.engaged:
            assert a.spread_s <= 0.037, a  # measured 0.0185 s at most (2026-12-16, examples 1-3)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["example1", "example2", "example3"])
def test_reallocation_after_faults_engages_every_engageable_target(name):
    doc = yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text())
    doc["planner"]["allocation"] = "schedule-search"
    for v in doc["vehicles"]:
        v["fault_probability"] = 0.1  # drawn at every arrival
    doc["faults"] = [{"vehicle": doc["vehicles"][1]["id"], "time_s": 40.0}]
    doc["seed"] = 3
    scenario = parse_scenario(yaml.safe_dump(doc), name)
    result = run(scenario)
    assert result.faults  # the scheduled one at least
    assert any(a.assigned_at_s > 40.0 for a in result.attempts)  # re-allocated after it
    _engageable_ok(result, scenario)


@pytest.mark.slow
def test_schedule_search_flies_example3_shorter_than_the_paper():
    scenario = load_scenario(ROOT / "scenarios" / "example3.yaml")
    doc = yaml.safe_load((ROOT / "scenarios" / "example3.yaml").read_text())
    doc["planner"]["allocation"] = "schedule-search"
    paper = run(scenario)
    search = run(parse_scenario(yaml.safe_dump(doc), "example3"))
    assert search.all_engaged and paper.all_engaged
    # measured: 222.8 s against 308.7 s
    assert search.total_time_s < 0.9 * paper.total_time_s
