"""The encoding envelope (issue 17): the validator refuses what cannot be flown or encoded, the
encoder saturates and wraps as MAVLink does beyond it, and the direct and mavlink links accept
the same scenarios."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from scenario_texts import TINY

from sitl_bridge.frames import FlatEarth
from sitl_bridge.mavlink.codec import parse_datagram
from sitl_bridge.mavlink.vehicle import STREAMS, VehicleServer
from sitl_bridge.runner import run
from sitl_bridge.scenario import MAX_AREA_LAT_DEG, ScenarioError, parse_scenario
from sitl_bridge.world.base import VehicleTruth
from sitl_bridge.world.world import World

FAST = """name: fast
origin: {lat_deg: %s, lon_deg: %s}
vehicle_types:
  fast: {alpha_theta: 1.0, alpha_v: 0.2, v_min_mps: %s, v_max_mps: %s, turn_rate_max_dps: 20}
vehicles:
  - {id: 1, type: fast, x_m: 0, y_m: 0, heading_deg: 90, speed_mps: %s}
targets:
  - {id: 1, x_m: %s, y_m: 0}
planner: {max_time_s: 200}
"""


def _fast(lat=0.0, lon=0.0, v=(250, 300), speed=280, target_x=20_000) -> str:
    return FAST % (lat, lon, v[0], v[1], speed, target_x)


@pytest.mark.parametrize("v_max", [656, 400, 1000])
def test_speeds_the_link_cannot_carry_are_refused_with_the_reason(v_max):
    with pytest.raises(ScenarioError, match=r"v_max_mps.*int16 cm/s") as e:
        parse_scenario(_fast(v=(250, v_max)), "fast.yaml")
    assert str(e.value).startswith("fast.yaml: vehicle_types.fast.v_max_mps:")


@pytest.mark.parametrize("lat", [89.99, -89.99, 90, -90, 84.9])
def test_near_polar_areas_are_refused_with_what_to_do(lat):
    with pytest.raises(ScenarioError, match=r"origin\.lat_deg: .*keep \|lat_deg\| <= 8") as e:
        parse_scenario(_fast(lat=lat), "polar.yaml")
    assert "latitude 85" in str(e.value)


@pytest.mark.slow
def test_the_edge_of_the_envelope_flies_on_both_links_alike():
    # as fast as a type may be, at the highest latitude this area allows, across the antimeridian
    lat = MAX_AREA_LAT_DEG - math.degrees(220_000 / 6_335_439.0) - 0.01
    text = _fast(lat=round(lat, 2), lon=179.5, target_x=20_000)
    sc = parse_scenario(text, "edge.yaml")
    direct = run(sc, "kinematic", link="direct")
    mav = run(sc, "kinematic", link="mavlink", latency_s=0.0)
    assert direct.all_engaged and mav.all_engaged
    (va, a), (vb, b) = direct.attempts[0].arrivals_s[0], mav.attempts[0].arrivals_s[0]
    print(f"edge of the envelope: direct {a:.3f} s, mavlink {b:.3f} s")
    assert (
        va == vb == 1 and abs(a - b) <= 0.05
    )  # measured 0.000: the same flight, whichever link carried it


def _truth(**kw) -> VehicleTruth:
    base = dict(vehicle=1, time_s=10.0, x_m=0.0, y_m=0.0, altitude_m=1000.0, course_deg=90.0,
                airspeed_mps=135.0, v_north_mps=0.0, v_east_mps=135.0, v_down_mps=0.0,
                roll_rad=0.0, pitch_rad=0.0, yaw_rad=math.pi / 2, roll_rate_rps=0.0,
                pitch_rate_rps=0.0, yaw_rate_rps=0.0, throttle=0.5, fuel_fraction=1.0,
                active=True)  # fmt: skip
    base.update(kw)
    return VehicleTruth(**base)


@pytest.mark.parametrize(
    "where",
    [
        dict(x_m=4.0e6),  # a long uncommanded flight east: 4,000 km (old: struct.error)
        dict(x_m=-3.9e7),  # round the world westward
        dict(y_m=9.0e6),  # beyond the pole on a flat earth
        dict(v_east_mps=900.0, airspeed_mps=900.0),  # faster than any field holds
        dict(altitude_m=5e9, throttle=3.0, fuel_fraction=-2.0),
    ],
)
def test_the_encoder_saturates_and_wraps_beyond_the_envelope(where):
    world = World(parse_scenario(TINY.replace("name: tiny", "name: tiny\norigin: "
                                              "{lat_deg: -33.95, lon_deg: 179.9}"), "t"),
                  "kinematic")  # fmt: skip
    server = VehicleServer(world)
    try:
        sysm = server.systems[1]
        tr = _truth(**where)
        msgs = []
        for msgid in STREAMS:
            msgs += parse_datagram(sysm.message(msgid, tr))[0]
        by = {m.get_type(): m for m in msgs}
        gpi, gps = by["GLOBAL_POSITION_INT"], by["GPS_RAW_INT"]
        assert -900_000_000 <= gpi.lat <= 900_000_000
        assert -1_800_000_000 <= gpi.lon < 1_800_000_000 and gps.lon == gpi.lon
        assert 0 <= gps.vel <= 65534 and abs(gpi.vy) <= 32767
        assert 0 <= by["VFR_HUD"].throttle <= 100
        if "x_m" in where and abs(where["x_m"]) < 1.9e7:  # the short way round: x comes back
            x, _ = FlatEarth(-33.95, 179.9).to_xy(gpi.lat * 1e-7, gpi.lon * 1e-7)
            assert x == pytest.approx(where["x_m"], abs=1.0)
        if "v_east_mps" in where:
            assert gps.vel == 65534 and gpi.vy == 32767
    finally:
        server.close()


def test_longitudes_wrap_and_come_back_across_the_antimeridian():
    f = FlatEarth(-33.95, 179.99)
    lat, lon = f.to_latlon(5_000.0, 0.0)
    assert -180.0 <= lon < -179.9
    assert f.to_xy(lat, lon)[0] == pytest.approx(5_000.0, abs=1e-6)
    assert f.to_xy(lat, lon + 360.0)[0] == pytest.approx(5_000.0, abs=1e-6)
    import numpy as np

    xy = f.to_xy_arrays(np.array([lat, lat]), np.array([lon, 179.99]))
    np.testing.assert_allclose(xy[:, 0], [5_000.0, 0.0], atol=1e-6)
    assert mavlink  # (the dialect's conventions: lat +-90e7, lon [-180e7, 180e7))
