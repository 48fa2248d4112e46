"""Whole runs over the MAVLink link in lockstep: JSBSim example1, determinism, the direct link
beside it, a fault learned from silence, and the run's .tlog read back."""

from __future__ import annotations

from pathlib import Path

import pytest

from planners.strategy import Decision
from sitl_bridge.report import summary
from sitl_bridge.runner import run
from sitl_bridge.scenario import load_scenario, parse_scenario

pytestmark = [pytest.mark.network]

ROOT = Path(__file__).resolve().parents[2]

FOUR = """name: four
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 90, speed_mps: 135}
  - {id: 2, type: type2, x_m: 0, y_m: 3000, heading_deg: 45, speed_mps: 130}
  - {id: 3, type: type1, x_m: 2000, y_m: -2000, heading_deg: 0, speed_mps: 140}
  - {id: 4, type: type2, x_m: -3000, y_m: 1000, heading_deg: 120, speed_mps: 125}
targets:
  - {id: 1, x_m: 9000, y_m: 4000, required: 2}
  - {id: 2, x_m: 4000, y_m: -9000, required: 2}
"""


def _timeless(s: dict) -> dict:
    s = dict(s)
    for key in ("max_decision_compute_s", "wall_s"):
        s.pop(key)
    return s


@pytest.mark.slow
def test_example1_on_jsbsim_over_mavlink_in_lockstep():
    scenario = load_scenario(ROOT / "scenarios" / "example1.yaml")
    first = run(scenario, "jsbsim")  # mavlink is the default link on JSBSim
    assert first.link == "mavlink"
    spread, miss = _engaged_all_engageable(first, scenario)
    print(f"jsbsim example1 over mavlink: worst spread {spread:.4f} s, worst miss {miss:.1f} m, "
          f"{first.link_stats}")  # fmt: skip
    assert spread <= 0.012  # measured 0.0059 s (2026-12-16, this test with -s; lockstep: repeats)
    assert miss <= 2.0  # measured 0.89 m (2026-12-16, same run)
    assert first.link_stats["own"]["ground_acks_accepted"] > 6000  # measured 12882 (2026-12-16)
    assert first.link_stats["own"]["vehicles_denied"] == 0
    second = run(scenario, "jsbsim")
    assert _timeless(summary(first)) == _timeless(summary(second))


@pytest.mark.slow
def test_direct_and_mavlink_links_agree_on_a_fault_free_scenario():
    scenario = parse_scenario(FOUR, "four")
    direct = run(scenario, "kinematic", link="direct")
    mav = run(scenario, "kinematic", link="mavlink", latency_s=0.0)
    assert direct.all_engaged and mav.all_engaged and not direct.faults
    d_alloc = [(d.time_s, [(j, v) for j, v, _ in d.assignments]) for d in direct.decisions]
    m_alloc = [(d.time_s, [(j, v) for j, v, _ in d.assignments]) for d in mav.decisions]
    assert [a for _, a in d_alloc] == [a for _, a in m_alloc]
    assert [t for t, _ in d_alloc] == pytest.approx([t for t, _ in m_alloc], abs=0.06)
    assert len(direct.attempts) == len(mav.attempts)
    worst = 0.0
    for a, b in zip(direct.attempts, mav.attempts, strict=True):
        assert (a.target, a.vehicles) == (b.target, b.vehicles)
        for (va, ta), (vb, tb) in zip(a.arrivals_s, b.arrivals_s, strict=True):
            assert va == vb
            worst = max(worst, abs(ta - tb))
    print(f"direct vs mavlink: largest arrival-time difference {worst:.4f} s")
    assert worst <= 0.0007  # measured 0.00031 s (2026-12-16, this test with -s)


@pytest.mark.slow
def test_a_fault_reaches_the_planner_only_as_silence():
    scenario = parse_scenario(FOUR, "four")
    base = run(scenario, "kinematic", link="mavlink")
    victim = base.attempts[0].vehicles[0]
    text = FOUR + f"faults:\n  - {{vehicle: {victim}, time_s: 20.0}}\n"
    result = run(parse_scenario(text, "four-fault"), "kinematic", link="mavlink")
    assert result.faults == ((victim, 20.0),)
    later = [d for d in result.decisions if d.time_s > 20.0]
    assert later, "the loss makes the planner allocate again"
    declared = later[0].time_s - 20.0
    # the planner hears of the loss only when the heartbeat timeout (3 s) has run out after the
    # last message, which the link's latency (0.05 s) delivered that much later
    assert 2.9 <= declared <= 3.0 + 0.05 + 0.06, declared
    assert all(victim not in vs for _, vs, _ in later[0].assignments)
    lost_target = base.attempts[0].target
    failed = [a for a in result.attempts if a.target == lost_target and not a.engaged]
    assert failed and f"vehicle {victim} lost" in failed[0].reason
    again = [a for a in result.attempts if a.target == lost_target and a.engaged]
    assert again and victim not in again[0].vehicles and again[0].assigned_at_s > 20.0
    assert result.link_stats["own"]["ground_declared_inactive"] == 1


def test_the_tlog_of_a_run_reads_back(tmp_path):
    from pymavlink import mavutil

    from sitl_bridge.mavlink.codec import TLOG_EPOCH_S

    scenario = parse_scenario(FOUR.replace("required: 2}\n  - {id: 2", "required: 2}\n#"), "t")
    path = tmp_path / "run.tlog"
    result = run(scenario, "kinematic", link="mavlink", link_options={"tlog": path})
    log = mavutil.mavlink_connection(str(path))
    beats: set[int] = set()
    gpi: dict[int, list[float]] = {}
    commands = acks = 0
    while (m := log.recv_match()) is not None:
        kind, t = m.get_type(), m._timestamp - TLOG_EPOCH_S
        if kind == "HEARTBEAT" and m.get_srcComponent() == 1:
            beats.add(m.get_srcSystem())
        elif kind == "GLOBAL_POSITION_INT":
            gpi.setdefault(m.get_srcSystem(), []).append(t)
        elif kind == "COMMAND_INT" and m.get_srcSystem() == 255:
            commands += 1
        elif kind == "COMMAND_ACK":
            acks += 1
    log.close()
    assert beats == {1, 2, 3, 4}
    for times in gpi.values():
        # measured 0.05 s (the last frame's 10 Hz slot; 2026-12-16, this test, lockstep)
        assert times[-1] == pytest.approx(result.end_time_s, abs=0.1)
        rate = (len(times) - 1) / (times[-1] - times[0])
        assert rate == pytest.approx(10.0, rel=1e-6)  # 10 Hz of simulated time (measured 8e-10)
    assert commands > 500 and acks == commands  # measured 1030 (2026-12-16)


def test_every_decision_is_an_event_of_the_run():
    """Guard: the decisions the runner reports are the strategy's (the tasking the referee
    judges against)."""
    result = run(parse_scenario(FOUR, "four"), "kinematic", link="mavlink")
    assert all(isinstance(d, Decision) for d in result.decisions)
    assigned = {(a.target, a.assigned_at_s) for a in result.attempts}
    declared = {(j, d.time_s) for d in result.decisions for j, _, _ in d.assignments}
    assert assigned == declared
    assert not result.disagreements


FAR = (
    FOUR.replace("name: four", "name: far")
    .replace("x_m: 9000, y_m: 4000", "x_m: 30000, y_m: 4000")
    .replace("x_m: 4000, y_m: -9000", "x_m: 4000, y_m: -30000")
)


@pytest.mark.slow
def test_a_vehicle_a_ground_station_takes_out_of_guided_is_replanned_around():
    """A ground station switches vehicle 1 to LOITER at 20 s and back to GUIDED at 60 s (over
    its own UDP socket, as QGroundControl would): the planner side treats it as unavailable,
    re-allocates its target to the others, and takes it back as free."""
    from mav_client import run_with_mode_switches

    result, sent = run_with_mode_switches(parse_scenario(FAR, "far"))
    first = result.decisions[0]
    assert any(1 in vs for _, vs, _ in first.assignments)
    out, back = sent[12], sent[15]
    during = [d for d in result.decisions if out < d.time_s < back]
    assert during and during[0].time_s - out <= 1.1  # the next heartbeat says LOITER
    assert all(1 not in vs for d in during for _, vs, _ in d.assignments)
    assert all(1 not in d.unallocated for d in during)
    t1 = next(j for j, vs, _ in first.assignments if 1 in vs)
    failed = [a for a in result.planner_attempts if a.target == t1 and not a.engaged]
    assert failed and "vehicle 1 lost" in failed[0].reason
    after = [d for d in result.decisions if d.time_s > back]
    assert after and after[0].time_s - back <= 1.1
    assert any(1 in vs for _, vs, _ in after[0].assignments) or 1 in dict(after[0].loiter)
    assert result.all_engaged


@pytest.mark.slow
def test_loss_does_not_fake_faults_and_commands_get_through():
    """20 % of datagrams lost both ways: no vehicle is declared inactive, every target is
    engaged, and the commands got through by acknowledgement and retry."""
    result = run(parse_scenario(FOUR, "four"), "kinematic", link="mavlink",
                 link_options={"impair": "loss=0.2"})  # fmt: skip
    s = {**result.link_stats, **result.link_stats["own"]}
    # measured 468 and 1035 lost, 425 retries (2026-12-16, this test; seeded: it repeats)
    assert s["to_vehicles_lost"] > 230 and s["to_planner_lost"] > 500
    assert s["ground_declared_inactive"] == 0 and not result.faults
    assert result.all_engaged and not result.disagreements
    assert s["ground_retries"] > 200
    again = run(parse_scenario(FOUR, "four"), "kinematic", link="mavlink",
                link_options={"impair": "loss=0.2"})  # fmt: skip
    assert _timeless(summary(again)) == _timeless(summary(result))  # seeded: it repeats


@pytest.mark.slow
def test_reordered_duplicated_and_jittered_datagrams_never_let_an_old_command_win():
    """Duplicates and reordering deliver old commands after newer ones; the vehicle must end
    each hold on the newest value (the planner side re-sends the newest, never an older one),
    and the run still engages every target."""
    result = run(parse_scenario(FOUR, "four"), "kinematic", link="mavlink",
                 link_options={"impair": "dup=0.3,reorder=0.3,jitter=0.05"})  # fmt: skip
    s = {**result.link_stats, **result.link_stats["own"]}
    # measured 783 and 715 (2026-12-16, this test; seeded)
    assert s["to_vehicles_duplicated"] > 350 and s["to_vehicles_reordered"] > 350
    assert result.all_engaged and s["ground_declared_inactive"] == 0
    spreads = [a.spread_s for a in result.attempts if a.engaged]
    print(f"dup/reorder/jitter: worst spread {max(spreads):.4f} s")
    assert max(spreads) <= 0.0025  # measured 0.0012 s (2026-12-16, this test with -s)


@pytest.mark.slow
def test_a_vehicle_whose_link_is_cut_for_ten_seconds_is_replanned_around_and_taken_back():
    scenario = parse_scenario(FAR, "far")
    result = run(scenario, "kinematic", link="mavlink",
                 link_options={"outages": {1: (20.0, 30.0)}})  # fmt: skip
    assert not result.faults  # the aircraft flew on
    first = result.decisions[0]
    assert any(1 in vs for _, vs, _ in first.assignments)
    during = [d for d in result.decisions if 20.0 < d.time_s < 30.0]
    assert during and 3.0 <= during[0].time_s - 20.0 <= 3.0 + 0.05 + 0.11
    assert all(1 not in vs for d in during for _, vs, _ in d.assignments)
    after = [d for d in result.decisions if d.time_s >= 30.0]
    # heard again: free for the next decision (measured 0.05 s, 2026-12-16)
    assert after and after[0].time_s - 30.0 <= 0.1
    assert any(1 in vs for _, vs, _ in after[0].assignments) or 1 in dict(after[0].loiter)
    assert result.all_engaged
    assert result.link_stats["own"]["ground_declared_inactive"] == 1


def _engaged_all_engageable(result, scenario) -> tuple[float, float]:
    n_active = len(scenario.vehicles) - len(result.faults)
    engaged = {a.target for a in result.attempts if a.engaged}
    for t in scenario.targets:
        if t.required <= n_active:
            assert t.id in engaged, (t, result.unengaged)
    spreads = [a.spread_s for a in result.attempts if a.engaged]
    misses = [d for a in result.attempts if a.engaged for _, d in a.miss_m]
    return max(spreads), max(misses)


@pytest.mark.slow
def test_example1_on_jsbsim_with_latency_and_its_compute_time_charged():
    scenario = load_scenario(ROOT / "scenarios" / "example1.yaml")
    result = run(scenario, "jsbsim", latency_s=0.2, charge_compute=True)
    spread, miss = _engaged_all_engageable(result, scenario)
    print(f"jsbsim example1, latency 0.2 s each way, compute charged: worst spread {spread:.4f} s,"
          f" worst miss {miss:.1f} m")  # fmt: skip
    # the decisions' compute time is charged, so it varies with the load: measured 0.0086 s under
    # a load of 19 on 2 cores (2026-12-16, this test with -s; README's quieter run 0.0078 s)
    assert spread <= 0.018
    assert "delay=0.2" in result.link_stats["impair"]


@pytest.mark.slow
def test_example1_on_jsbsim_over_a_lossy_link_with_an_outage():
    """20 % loss both ways, and vehicle 1's link cut for 10 s mid-flight."""
    scenario = load_scenario(ROOT / "scenarios" / "example1.yaml")
    result = run(scenario, "jsbsim",
                 link_options={"impair": "loss=0.2", "outages": {1: (60.0, 70.0)}})  # fmt: skip
    spread, miss = _engaged_all_engageable(result, scenario)
    s = result.link_stats["own"]
    print(f"jsbsim example1, 20 % loss and a 10 s outage: worst spread {spread:.4f} s, worst miss "
          f"{miss:.1f} m, {s['ground_retries']} retries")  # fmt: skip
    assert spread <= 0.06  # measured 0.0303 s (2026-12-16, this test with -s; seeded loss)
    # declared inactive: the outage once, and each real fault once (loss alone: never)
    assert s["ground_declared_inactive"] == 1 + len(result.faults)
