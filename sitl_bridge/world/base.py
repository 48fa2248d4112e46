"""The one small interface every backend satisfies (kinematic model (1), JSBSim).

A backend owns the simulated aircraft and nothing else: no planner, no sockets, no files.
The world (:mod:`sitl_bridge.world.world`) drives it: ``reset`` once, then repeatedly ``apply``
setpoints, ``advance`` simulated time (which returns every frame's ground-truth positions, for
the referee) and read ``truth``; ``fail`` makes a vehicle inactive (it stops answering
commands). :func:`check_backend` is the conformance check every backend passes."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from planners.model import VehicleType
from planners.records import Setpoint, Telemetry


@dataclass(frozen=True)
class VehicleInit:
    """Initial condition of one vehicle in the local frame (x east, y north, compass heading)."""

    vehicle: int
    vtype: VehicleType
    x_m: float
    y_m: float
    heading_deg: float
    speed_mps: float
    altitude_m: float


@dataclass(frozen=True)
class VehicleTruth:
    """Ground truth of one vehicle: what the simulator knows, and what the vehicle side of a
    MAVLink link reports (GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD, SYS_STATUS)."""

    vehicle: int
    time_s: float
    x_m: float
    y_m: float
    altitude_m: float
    course_deg: float  # compass degrees of the horizontal velocity
    airspeed_mps: float
    v_north_mps: float
    v_east_mps: float
    v_down_mps: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    roll_rate_rps: float
    pitch_rate_rps: float
    yaw_rate_rps: float
    throttle: float  # 0..1
    fuel_fraction: float  # 0..1 of the initial load (1 where there is no fuel to run out of)
    active: bool

    def telemetry(self) -> Telemetry:
        return Telemetry(
            self.vehicle, self.time_s, self.x_m, self.y_m, self.altitude_m, self.course_deg,
            self.airspeed_mps, self.active,
        )  # fmt: skip

    @property
    def heading_rate_rps(self) -> float:
        """Rate of the Euler yaw angle (clockwise positive) from the body rates."""
        c = math.cos(self.pitch_rad)
        sphi, cphi = math.sin(self.roll_rad), math.cos(self.roll_rad)
        return (self.pitch_rate_rps * sphi + self.yaw_rate_rps * cphi) / max(c, 1e-3)


class Backend(Protocol):
    name: str

    def reset(self, vehicles: Sequence[VehicleInit]) -> None:
        """Place the vehicles at their initial conditions; simulated time becomes 0."""

    def apply(self, setpoints: Sequence[Setpoint]) -> None:
        """Hold these setpoints from now on (inactive vehicles ignore them)."""

    def advance(self, dt_s: float) -> np.ndarray:
        """Advance simulated time by ``dt_s`` (any positive ``dt_s`` by at least one frame; a
        period that is not a whole number of frames is rounded to the nearest, never to zero;
        0 or less: nothing). Returns the ground-truth
        horizontal positions at the end of every frame, shape (frames, vehicles, 2): x, y in
        the order of ``reset``."""

    def truth(self) -> list[VehicleTruth]:
        """Current ground truth of every vehicle, in the order of ``reset``."""

    def telemetry(self) -> list[Telemetry]:
        """``truth()`` as the planners' records."""

    def fail(self, vehicle: int) -> None:
        """Make ``vehicle`` inactive for the rest of the run. (A backend may also make a vehicle
        inactive by itself, e.g. out of fuel on JSBSim: its truth says so, and the world
        records it as a fault.)"""

    @property
    def time_s(self) -> float:
        """Simulated time since ``reset``."""

    @property
    def frame_s(self) -> float:
        """The simulation step: ``advance`` moves time by whole frames."""


def check_backend(backend: Backend, vehicles: Sequence[VehicleInit]) -> None:
    """Conformance check (as Gymnasium's ``env_checker``): raises ``AssertionError`` naming the
    broken rule. Flies ``vehicles`` for a few seconds."""
    backend.reset(vehicles)
    ids = [v.vehicle for v in vehicles]
    if backend.time_s != 0.0:
        raise AssertionError(f"time after reset is {backend.time_s}, not 0")
    truth = backend.truth()
    if [t.vehicle for t in truth] != ids:
        raise AssertionError("truth() is not in the order of reset()")
    for v, t in zip(vehicles, truth, strict=True):
        if math.hypot(t.x_m - v.x_m, t.y_m - v.y_m) > 1.0:
            raise AssertionError(f"vehicle {v.vehicle} does not start where it was placed")
        if abs((t.course_deg - v.heading_deg + 180.0) % 360.0 - 180.0) > 1.0:
            raise AssertionError(f"vehicle {v.vehicle} does not start on its heading")
        if not t.active:
            raise AssertionError(f"vehicle {v.vehicle} is inactive at the start")
    if [t.telemetry() for t in truth] != backend.telemetry():
        raise AssertionError("telemetry() is not truth() as records")
    odd = 0.7 * backend.frame_s  # below one frame: must still advance
    track = backend.advance(odd)
    if backend.time_s <= 0.0:
        raise AssertionError("advance() of less than a frame did not advance time")
    if track.shape[1:] != (len(vehicles), 2) or track.shape[0] < 1:
        raise AssertionError(f"advance() track has shape {track.shape}")
    t0 = backend.time_s
    track = backend.advance(1.0)
    frames = round(1.0 / backend.frame_s)
    if track.shape[0] != frames or abs(backend.time_s - t0 - frames * backend.frame_s) > 1e-9:
        raise AssertionError("advance(1.0) did not step a whole number of frames")
    last = backend.truth()
    if not np.allclose(track[-1], [[t.x_m, t.y_m] for t in last], atol=1e-6):
        raise AssertionError("the track's last frame is not truth()")
    for v, t in zip(vehicles, last, strict=True):
        moved = math.hypot(t.x_m - v.x_m, t.y_m - v.y_m)
        if not 0.5 * v.speed_mps <= moved / backend.time_s <= 1.5 * v.speed_mps:
            raise AssertionError(f"vehicle {v.vehicle} moved {moved:.1f} m in {backend.time_s} s")
        if not all(math.isfinite(x) for x in (t.roll_rad, t.pitch_rad, t.v_down_mps)):
            raise AssertionError(f"vehicle {v.vehicle}: non-finite attitude")
    turn = vehicles[0]
    backend.apply([Setpoint(turn.vehicle, (turn.heading_deg + 90.0) % 360.0, turn.speed_mps,
                            turn.altitude_m)])  # fmt: skip
    backend.advance(3.0)
    turned = backend.truth()[0].course_deg - last[0].course_deg
    if not 3.0 < (turned + 180.0) % 360.0 - 180.0 < 90.0:
        raise AssertionError(f"a 90-degree right heading step turned {turned:.1f} deg in 3 s")
    backend.fail(turn.vehicle)
    backend.advance(0.5)
    if backend.truth()[0].active:
        raise AssertionError("a failed vehicle is still active")
    backend.apply([Setpoint(turn.vehicle, turn.heading_deg, turn.speed_mps, turn.altitude_m)])
