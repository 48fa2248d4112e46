"""JSBSim backend: model (1) with the identified parameters against the F-16 (the backend reads
its autopilot's reference model from aircraft/f16.yaml), a random setpoint sequence, and fail()."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.model import State, VehicleType, compass_deg_to_theta, simulate, theta_to_compass_deg
from planners.records import Setpoint
from sitl_bridge.world.autopilot import ReferenceModel
from sitl_bridge.world.base import VehicleInit
from sitl_bridge.world.jsbsim_backend import (
    JSBSimBackend,
    identified_vehicle_type,
    load_reference,
)

pytestmark = [pytest.mark.slow, pytest.mark.jsbsim]


@pytest.fixture(scope="module")
def vtype() -> VehicleType:
    return identified_vehicle_type("f16", "f16_identified")


def test_backend_flies_the_identified_configuration(vtype: VehicleType) -> None:
    b = JSBSimBackend()
    assert b.configuration("f16") == (load_reference("f16"), 1500.0)
    b.reset([VehicleInit(1, vtype, 0.0, 0.0, 0.0, 135.0, 1000.0)])
    assert b.autopilot(1).ref == load_reference("f16")
    assert b.fdm(1)["propulsion/tank[0]/contents-lbs"] == pytest.approx(1500.0, abs=1.0)


def test_turn_rate_schedule_interpolates_and_holds_at_the_ends() -> None:
    r = ReferenceModel(
        turn_rate_max_dps=8.0,
        schedule_speeds_mps=(121.0, 135.0, 148.0),
        schedule_altitudes_m=(1000.0, 1600.0),
        schedule_rates_dps=((10.0, 12.0, 11.0), (8.0, 10.0, 9.0)),
    )
    assert r.turn_rate_dps(135.0, 1000.0) == 12.0
    assert r.turn_rate_dps(128.0, 1000.0) == pytest.approx(11.0)
    assert r.turn_rate_dps(135.0, 1300.0) == pytest.approx(11.0)
    assert r.turn_rate_dps(100.0, 500.0) == 10.0
    assert r.turn_rate_dps(200.0, 3000.0) == 9.0
    assert ReferenceModel(turn_rate_max_dps=7.0).turn_rate_dps(135.0, 1000.0) == 7.0
    bad = [
        dict(schedule_rates_dps=((10.0,),)),  # one rate for two speeds
        dict(schedule_rates_dps=((10.0, 12.0), (9.0, 11.0))),  # two rows for one altitude
        dict(schedule_speeds_mps=(121.0, 121.0)),
        dict(schedule_rates_dps=((10.0, 0.0),)),
    ]
    for kw in bad:
        args = dict(
            schedule_speeds_mps=(121.0, 135.0),
            schedule_altitudes_m=(1000.0,),
            schedule_rates_dps=((10.0, 12.0),),
        )
        args.update(kw)
        with pytest.raises(ValueError):
            ReferenceModel(**args)


def test_backend_reads_the_schedule() -> None:
    assert not load_reference("f16").schedule_speeds_mps  # the default: one turn-rate limit
    ref = load_reference("f16-agile")
    assert len(ref.schedule_speeds_mps) == 3 and len(ref.schedule_altitudes_m) == 2
    assert ref.turn_rate_max_dps == min(min(row) for row in ref.schedule_rates_dps)


def _one(vtype: VehicleType, speed: float = 135.0, alt: float = 1000.0) -> JSBSimBackend:
    b = JSBSimBackend()
    b.reset([VehicleInit(1, vtype, 0.0, 0.0, 0.0, speed, alt)])
    return b


@pytest.mark.parametrize("heading_deg", [90.0, 270.0], ids=["right", "left"])
def test_heading_step_matches_model(vtype: VehicleType, heading_deg: float) -> None:
    """A 90-deg heading step either way (the file's aileron-driven flaperon lift makes the two
    directions differ): model (1) with the identified parameters stays within 100 m."""
    b = _one(vtype)
    b.apply([Setpoint(1, heading_deg, 135.0, 1000.0)])
    track = []
    for _ in range(60):
        b.advance(1.0)
        t = b.telemetry()[0]
        track.append((t.x_m, t.y_m))
    theta_bar = compass_deg_to_theta(heading_deg)
    _ts, xs = simulate(
        State(0.0, 0.0, compass_deg_to_theta(0.0), 135.0),
        vtype,
        lambda _t, _x: (theta_bar, 135.0),
        60.0,
        dt_s=0.05,
    )
    model = xs[20::20, :2]  # once a second
    dist = np.hypot(*(np.array(track) - model).T)
    # measured 37.4 m right, 69.5 m left (2026-12-17, JSBSim is deterministic); the bound is
    # under twice the worse
    assert float(dist.max()) < 100.0, f"max distance {dist.max():.1f} m"


def test_random_setpoints_stay_in_envelope(vtype: VehicleType) -> None:
    rng = np.random.default_rng(12345)
    b = _one(vtype, alt=1500.0)
    alt = 1500.0
    for k in range(300):
        if k % 20 == 0:
            b.apply(
                [
                    Setpoint(
                        1,
                        float(rng.uniform(0.0, 360.0)),
                        float(rng.uniform(vtype.v_min_mps, vtype.v_max_mps)),
                        alt,
                    )
                ]
            )
        b.advance(1.0)
        t = b.telemetry()[0]
        fdm = b.fdm(1)
        vals = [t.x_m, t.y_m, t.altitude_m, t.heading_deg, t.speed_mps]
        assert all(math.isfinite(v) for v in vals)
        # measured over the 300 s (2026-12-17, deterministic): altitude within 18.3 m, speed
        # at least 5.8 m/s inside the envelope at both ends, |phi| 82.2 deg, |theta| 13.5 deg,
        # alpha 19.4 deg; the bank and alpha bounds are the airframe's (a knife edge, the
        # stall), the others about twice the measured
        assert abs(t.altitude_m - alt) < 40.0
        assert vtype.v_min_mps <= t.speed_mps <= vtype.v_max_mps
        assert abs(fdm["attitude/phi-deg"]) < 88.0
        assert abs(fdm["attitude/theta-deg"]) < 27.0
        assert fdm["aero/alpha-deg"] < 26.0
    assert theta_to_compass_deg(0.0) == 90.0


def test_fail_stops_answering(vtype: VehicleType) -> None:
    b = _one(vtype)
    b.advance(2.0)
    b.fail(1)
    h0 = b.telemetry()[0].heading_deg
    b.apply([Setpoint(1, (h0 + 90.0) % 360.0, 148.0, 2000.0)])
    b.advance(10.0)
    t = b.telemetry()[0]
    assert not t.active
    assert abs((t.heading_deg - h0 + 180.0) % 360.0 - 180.0) < 10.0
    assert b.fdm(1)["fcs/throttle-cmd-norm"] == 0.0


def test_a_vehicle_out_of_fuel_is_lost(vtype: VehicleType) -> None:
    b = JSBSimBackend(fuel_lbs=6.0)  # 12 lbs in all: a few seconds of flight
    b.reset([VehicleInit(1, vtype, 0.0, 0.0, 0.0, 148.0, 1000.0)])
    b.apply([Setpoint(1, 0.0, 148.0, 1000.0)])
    for _ in range(120):
        b.advance(1.0)
        if not b.telemetry()[0].active:
            break
    assert not b.telemetry()[0].active
    assert b.fuel_left_lbs(1) < 5.0
    assert b.fdm(1)["fcs/throttle-cmd-norm"] == 0.0


def test_each_vehicle_flies_its_own_configuration() -> None:
    from sitl_bridge.airframes import identified_vehicle_type as ident

    b = JSBSimBackend()
    b.reset(
        [
            VehicleInit(1, ident("f16"), 0.0, 0.0, 0.0, 135.0, 1000.0),
            VehicleInit(2, ident("f16-agile-light"), 2000.0, 0.0, 0.0, 135.0, 1000.0),
        ]
    )
    assert b.autopilot(1).ref.turn_rate_max_dps == 11.8
    assert not b.autopilot(1).ref.schedule_speeds_mps
    assert b.autopilot(2).ref == load_reference("f16-agile-light")
    assert b.autopilot(2).ref.schedule_speeds_mps
    assert b.fuel_left_lbs(1) == pytest.approx(3000.0, abs=2.0)
    assert b.fuel_left_lbs(2) == pytest.approx(1000.0, abs=2.0)
