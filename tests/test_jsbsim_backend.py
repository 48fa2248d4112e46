"""JSBSim backend: model (1) with the identified parameters against the F-16 (the backend reads
its autopilot's reference model from aircraft/f16.yaml), a random setpoint sequence, and fail()."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.model import State, VehicleType, compass_deg_to_theta, simulate, theta_to_compass_deg
from planners.records import Setpoint
from sitl_bridge.backends.base import VehicleInit
from sitl_bridge.backends.jsbsim_backend import (
    JSBSimBackend,
    identified_vehicle_type,
    load_reference,
)


@pytest.fixture(scope="module")
def vtype() -> VehicleType:
    return identified_vehicle_type("f16", "f16_identified")


def test_backend_flies_the_identified_reference() -> None:
    assert JSBSimBackend().reference == load_reference("f16")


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
        assert abs(t.altitude_m - alt) < 100.0
        assert vtype.v_min_mps - 8.0 < t.speed_mps < vtype.v_max_mps + 8.0
        assert abs(fdm["attitude/phi-deg"]) < 88.0
        assert abs(fdm["attitude/theta-deg"]) < 30.0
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
