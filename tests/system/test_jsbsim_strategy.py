"""The whole strategy on JSBSim F-16s (in-process link), beside the kinematic backend."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl_bridge.runner import planning_types, run
from sitl_bridge.scenario import load_scenario, parse_scenario

pytestmark = [pytest.mark.slow, pytest.mark.jsbsim]

ROOT = Path(__file__).resolve().parents[2]


def _example1(airframe: str):
    path = ROOT / "scenarios" / "example1.yaml"
    if airframe == "f16":
        return load_scenario(path)
    types = f"vehicle_types:\n  type1: {{airframe: {airframe}}}\norigin:"
    return parse_scenario(path.read_text().replace("origin:", types, 1), f"example1-{airframe}")


@pytest.mark.parametrize("airframe", ["f16", "f16-agile", "f16-agile-light"])
def test_example1_on_jsbsim_engages_every_engageable_target(airframe):
    scenario = _example1(airframe)
    if airframe != "f16":  # the planners fly the configuration's identified model (1)
        assert planning_types(scenario, "jsbsim")[1].airframe == airframe
    result = run(scenario, backend="jsbsim", link="direct")  # over MAVLink: test_mavlink_run
    n_active = len(scenario.vehicles) - len(result.faults)
    engaged = {a.target for a in result.attempts if a.engaged}
    for t in scenario.targets:
        if t.required <= n_active:
            assert t.id in engaged, (t, result.unengaged, result.attempts)
    spreads = [a.spread_s for a in result.attempts if a.engaged]
    misses = [d for a in result.attempts if a.engaged for _, d in a.miss_m]
    # about twice the worst measured, well inside the engagement definition (tolerance 1 s,
    # capture 50 m): measured 0.0081 s / 2.30 m (f16), 0.0104 s / 0.62 m (agile), 0.0045 s /
    # 0.99 m (agile-light) (2026-12-16, this test with -s; in process: it repeats)
    assert max(spreads) <= 0.021
    assert max(misses) <= 4.6
    print(
        f"jsbsim example1 ({airframe}): total {result.total_time_s:.2f} s, worst spread "
        f"{max(spreads):.4f} s, worst miss {max(misses):.2f} m"
    )


def test_planners_on_jsbsim_use_the_identified_envelope():
    scenario = load_scenario(ROOT / "scenarios" / "example1.yaml")
    kin = planning_types(scenario, "kinematic")
    jsb = planning_types(scenario, "jsbsim")
    assert kin[1].name == "type1" and kin[1].turn_rate_max_dps == 20.0
    assert jsb[1].name == "f16-identified"
    assert jsb[1].turn_rate_max_dps < 20.0  # the F-16 is lift-limited at these speeds
    # a scenario that redefines the type keeps its own values on JSBSim too
    text = (
        (ROOT / "scenarios" / "example1.yaml")
        .read_text()
        .replace(
            "origin:",
            "vehicle_types:\n  type1: {alpha_theta: 0.9, alpha_v: 0.05, v_min_mps: 125,"
            " v_max_mps: 145, turn_rate_max_dps: 11}\norigin:",
        )
    )
    custom = planning_types(parse_scenario(text, "custom"), "jsbsim")
    assert custom[1].turn_rate_max_dps == 11.0


def test_running_out_of_fuel_is_recorded_as_a_fault():
    """A vehicle whose fuel runs out is lost (JSBSim's own fuel burn, from a tiny load): the run
    records it as a fault and reports the target it can no longer engage."""
    from sitl_bridge.world.jsbsim_backend import JSBSimBackend

    text = (
        "name: dry\nvehicles:\n"
        "  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 0, speed_mps: 135}\n"
        "  - {id: 2, type: type1, x_m: 500, y_m: 0, heading_deg: 0, speed_mps: 135}\n"
        "targets:\n  - {id: 1, x_m: 0, y_m: 30000, required: 2}\n"
    )
    scenario = parse_scenario(text, "dry")
    sims = [JSBSimBackend(fuel_lbs=6.0)]
    result = run(scenario, backend=sims[0], link="direct")
    # the first vehicle to run dry leaves the target one vehicle short: the run ends there
    assert len(result.faults) >= 1
    for vehicle, t in result.faults:
        assert 0.0 < t < 120.0
        assert sims[0].fuel_left_lbs(vehicle) < 5.0
    assert dict(result.unengaged).keys() == {1}
    assert not any(a.engaged for a in result.attempts)
    assert result.end_time_s < 120.0


def test_altitudes_outside_the_identified_band_are_warned_about():
    from sitl_bridge.runner import altitude_warnings

    assert altitude_warnings(load_scenario(ROOT / "scenarios" / "example1.yaml"), "jsbsim") == []
    ex3 = load_scenario(ROOT / "scenarios" / "example3.yaml")
    (line,) = altitude_warnings(ex3, "jsbsim")
    assert line.startswith("vehicles 6, 7, 8, 9, 10 fly at 1750-2350 m, outside the 1000-1600 m")
    assert altitude_warnings(ex3, "kinematic") == []


def test_planners_use_the_envelope_over_the_altitudes_flown():
    """A scheduled configuration turns harder low down: planners of vehicles that all fly at
    1000 m get its lowest sustained turn at 1000 m, not the band's."""
    from sitl_bridge.airframes import load_identified

    ident = load_identified("f16-agile")
    at_1000 = min(r for k, r in ident["sustained_turn_rate_dps"].items() if k.endswith("_h1000"))
    text = (
        "name: low\nvehicle_types:\n  agile: {airframe: f16-agile}\nvehicles:\n"
        "  - {id: 1, type: agile, x_m: 0, y_m: 0, heading_deg: 0, speed_mps: 135,"
        " altitude_m: 1000}\n"
        "  - {id: 2, type: type1, x_m: 0, y_m: 0, heading_deg: 0, speed_mps: 135,"
        " altitude_m: 1000}\n"
        "  - {id: 3, type: type1, x_m: 0, y_m: 0, heading_deg: 0, speed_mps: 135,"
        " altitude_m: 1600}\n"
        "targets:\n  - {id: 1, x_m: 1, y_m: 1}\n"
    )
    sc = parse_scenario(text, "low")
    assert sc.vehicle_type(sc.vehicles[0]).turn_rate_max_dps == ident["turn_rate_max_dps"]
    jsb = planning_types(sc, "jsbsim")
    assert jsb[1].turn_rate_max_dps == at_1000 > ident["turn_rate_max_dps"]
    assert jsb[1].name == "agile" and jsb[1].airframe == "f16-agile"
    assert jsb[2].turn_rate_max_dps == jsb[3].turn_rate_max_dps == 11.8  # one limit everywhere
    assert planning_types(sc, "kinematic")[1] == sc.vehicle_type(sc.vehicles[0])
