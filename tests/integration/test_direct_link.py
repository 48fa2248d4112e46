"""The direct link with latency and impairment (issue 18: latency and impairment wrap either
link), the one shape of ``stats()`` on both links, and the ports that compose a run."""

from __future__ import annotations

import itertools
import json

import pytest
from scenario_texts import PAIR

from planners.records import Setpoint
from sitl_bridge.cli import main
from sitl_bridge.envelope import planning_envelope
from sitl_bridge.link import STATS_KEYS, DirectLink, make_link
from sitl_bridge.ports import PlannerPort, build_strategy
from sitl_bridge.pytest_plugin import fly
from sitl_bridge.runner import run
from sitl_bridge.runspec import RunSpec, RunSpecError
from sitl_bridge.scenario import parse_scenario
from sitl_bridge.world.world import World

DT = 0.05


def _step(link: DirectLink, world: World, setpoints=()) -> list:
    t = world.time_s
    link.to_planner()
    view = link.telemetry(t)
    link.send(list(setpoints), t)
    link.to_world()
    world.advance(DT)
    return view


def test_latency_on_the_direct_link_delays_both_ways_by_exactly_latency_s():
    world = World(parse_scenario(PAIR, "pair"), "kinematic")
    link = make_link("direct", world, latency_s=0.2)
    views = [_step(link, world) for _ in range(3)]
    assert views == [[], [], []]  # nothing has arrived in the first 0.2 s
    for _ in range(3):
        _step(link, world)
    t = world.time_s
    link.to_planner()
    seen = link.telemetry(t)
    assert [tm.vehicle for tm in seen] == [1, 2]
    assert all(tm.time_s == pytest.approx(t - 0.2) for tm in seen)  # exactly 0.2 s old
    sp = Setpoint(1, 180.0, 130.0, 1000.0)
    sent_s = world.time_s
    link.send([sp], sent_s)
    arrived_s = None
    for _ in range(10):
        link.to_world()
        if arrived_s is None and world.commanded(1) is not None:
            arrived_s = world.time_s  # when it took effect
        world.advance(DT)
    assert arrived_s == pytest.approx(sent_s + 0.2)  # a multiple of the step: exact
    st = link.stats()
    assert st["latency_s"] == 0.2 and st["setpoints_sent"] == st["setpoints_delivered"] == 1


def test_loss_on_the_direct_link_drops_setpoints_and_samples_and_repeats_with_the_seed():
    def fly(seed: int) -> tuple[dict, list]:
        world = World(parse_scenario(PAIR, "pair").with_seed(seed), "kinematic")
        link = make_link("direct", world, impair="loss=0.3")
        got = []
        for k in range(200):
            sp = Setpoint(1, (90.0 + k) % 360.0, 130.0, 1000.0)
            _step(link, world, [sp])
            c = world.commanded(1)
            got.append(None if c is None else c.heading_deg)
        return link.stats(), got

    st, got = fly(1)
    # measured (seed 1, 2026-12-17): 57 of 200 batches lost; 116 of 400 samples (seed 2: 60, 135)
    assert 30 <= st["setpoints_lost"] <= 90 and st["to_vehicles_lost"] == st["setpoints_lost"]
    assert st["setpoints_sent"] == 200
    assert st["setpoints_delivered"] + st["setpoints_lost"] == 200  # no dup: each one or other
    assert 60 <= st["to_planner_lost"] <= 180
    assert st["telemetry_samples"] + st["to_planner_lost"] == 400
    held = sum(1 for a, b in itertools.pairwise(got) if a == b)
    assert held == st["setpoints_lost"] - (got[0] is None)  # a lost batch: the old one holds
    assert fly(1) == (st, got)  # seeded: the same losses again
    assert fly(2)[0]["setpoints_lost"] != st["setpoints_lost"]  # another seed, other losses


def test_total_loss_leaves_the_planner_blind_and_the_vehicles_uncommanded():
    world = World(parse_scenario(PAIR, "pair"), "kinematic")
    link = make_link("direct", world, impair="loss=1")
    for _ in range(20):
        assert _step(link, world, [Setpoint(1, 0.0, 130.0, 1000.0)]) == []
    assert world.commanded(1) is None


def test_silence_on_the_direct_link_makes_a_vehicle_inactive_after_the_heartbeat_timeout():
    def inactive_steps(timeout_s: float) -> int:
        world = World(parse_scenario(PAIR, "pair"), "kinematic")
        link = make_link("direct", world, impair="loss=0.5", heartbeat_timeout_s=timeout_s)
        return sum(not tm.active for _ in range(200) for tm in _step(link, world))

    assert inactive_steps(3.0) == 0  # any sample counts: a lossy link fakes no fault
    assert inactive_steps(0.1) > 20  # measured 40 (seeded): silences of 3 steps or more


def test_an_outage_on_the_delayed_direct_link_is_known_at_once_and_ends():
    world = World(parse_scenario(PAIR, "pair"), "kinematic", outages={1: (1.0, 2.0)})
    link = make_link("direct", world, latency_s=0.05)
    active, sampled = {}, {}
    for _ in range(60):
        t = round(world.time_s, 2)
        view = {tm.vehicle: tm for tm in _step(link, world)}
        if 1 in view:  # (nothing at 0: the first sample arrives at 0.05)
            active[t], sampled[t] = view[1].active, round(view[1].time_s, 2)
    assert active[0.95] and active[1.0] is False and active[1.95] is False
    assert sampled[1.95] == sampled[2.0] == 0.95  # nothing crossed during the cut
    assert active[2.05] and sampled[2.05] == 2.0  # the first sample after it, 0.05 s late
    assert link.stats()["telemetry_cut"] == 20 and link.stats()["setpoints_cut"] == 0


@pytest.mark.slow  # 5 s measured
def test_an_impaired_direct_run_repeats_exactly_and_engages():
    sc = parse_scenario(PAIR, "pair")
    opts = {"latency_s": 0.1, "impair": "loss=0.1,dup=0.05,reorder=0.05,jitter=0.02"}
    first = run(RunSpec(sc, "kinematic", "direct", **opts))
    again = run(RunSpec(sc, "kinematic", "direct", **opts))
    assert first.all_engaged and first.link == "direct"
    st = first.link_stats
    assert st["setpoints_lost"] > 0 and st["to_planner_duplicated"] > 0
    assert "delay=0.1" in st["impair"] and st["latency_s"] == 0.1
    assert st == again.link_stats and first.attempts == again.attempts
    assert first.trajectory == again.trajectory


def test_both_links_report_stats_of_one_shape():
    sc = parse_scenario(PAIR, "pair")
    for link in ("direct", "mavlink"):
        result = run(sc, "kinematic", link=link)
        st = result.link_stats
        assert tuple(st) == STATS_KEYS, link
        assert st["link"] == link and st["telemetry_samples"] > 0, st
        assert st["setpoints_sent"] > 0 and st["setpoints_delivered"] > 0, st
        assert isinstance(st["own"], dict)
    assert st["latency_s"] == 0.05 and st["own"]["ground_acks_accepted"] > 0  # mavlink's


@pytest.mark.slow  # 5 s measured (three runs through the CLI)
def test_run_and_batch_take_latency_and_impairment_on_the_direct_link(tmp_path, capsys):
    path = tmp_path / "pair.yaml"
    path.write_text(PAIR)
    out = tmp_path / "run"
    argv = ["run", str(path), "--link", "direct", "--latency-s", "0.1", "--impair", "loss=0.05",
            "--out", str(out), "--no-plot"]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["link"] == "direct" and summary["link_stats"]["latency_s"] == 0.1
    assert list(summary["link_stats"]) == list(STATS_KEYS)
    assert summary["link_stats"]["setpoints_lost"] > 0
    # without --link, on kinematic: the latency applies to the default link, direct
    out2 = tmp_path / "run2"
    assert main(["run", str(path), "--latency-s", "0.1", "--out", str(out2), "--no-plot"]) == 0
    assert json.loads((out2 / "summary.json").read_text())["link"] == "direct"
    assert "note:" not in capsys.readouterr().err
    b = tmp_path / "batch"
    argv = ["batch", str(path), "--link", "direct", "--impair", "dup=0.1", "--workers", "1",
            "--out", str(b), "--no-plot"]  # fmt: skip
    assert main(argv) == 0
    (run_file,) = (b / "runs").glob("pair_seed*_kinematic.json")
    row = json.loads(run_file.read_text())
    assert row["link"] == "direct" and row["link_stats"]["to_planner_duplicated"] > 0
    # the pytest plugin's runs (sitl_run, or fly without pytest) take them too
    flown = fly(path, link="direct", latency_s=0.1, impair="reorder=0.2")
    assert flown.all_engaged and flown.summary["link"] == "direct"
    assert flown.summary["link_stats"]["latency_s"] == 0.1
    assert flown.summary["link_stats"]["to_vehicles_reordered"] > 0
    plain = RunSpec(parse_scenario(PAIR, "pair"), "kinematic", "direct")
    delayed = RunSpec(parse_scenario(PAIR, "pair"), "kinematic", "direct", latency_s=0.1)
    lossy = RunSpec(parse_scenario(PAIR, "pair"), "kinematic", "direct", impair="loss=0.05")
    assert len({plain.key, delayed.key, lossy.key}) == 3  # the resume key has them
    assert plain.link_options() == {} and plain.latency_s == 0.0 and plain.impair is None
    with pytest.raises(RunSpecError, match="gcs: needs the mavlink link"):
        RunSpec(parse_scenario(PAIR, "pair"), "kinematic", "direct", gcs=("udpout:1.2.3.4:5",))


class _Referee:
    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def assign(self, target, vehicles, time_s, planned_arrival_s) -> None:
        self.calls.append(("assign", target, tuple(vehicles), time_s))

    def given_up(self, target, time_s, reason) -> None:
        self.calls.append(("given_up", target, time_s, reason))


def test_the_planner_port_hands_the_tasking_to_the_referee_and_times_decisions():
    sc = parse_scenario(PAIR, "pair")
    world = World(sc, "kinematic")
    link = make_link("direct", world)
    referee = _Referee()
    port = PlannerPort(build_strategy(sc, planning_envelope(sc, world.name)), link, referee)
    step = port.decide(0.0)
    assert step.time_s == 0.0 and step.compute_s > 0.0 and not step.done
    assert {sp.vehicle for sp in step.setpoints} == {1, 2}
    assert [c[:3] for c in referee.calls] == [("assign", 1, (1, 2))]
    assert port.heard() == {1, 2}  # liveness: both heard, active
    port.finish(0.0)
    assert referee.calls[-1] == ("given_up", 1, 0.0, "the run ended before every member arrived")
