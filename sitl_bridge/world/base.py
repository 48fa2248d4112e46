"""The one small interface every backend satisfies (kinematic model (1), JSBSim).

A backend owns the simulated aircraft and nothing else: no planner, no sockets, no files.
The world (:mod:`sitl_bridge.world.world`) drives it: ``reset`` once, then repeatedly ``apply``
setpoints, ``advance`` simulated time (which returns every frame's ground-truth positions, for
the referee) and read ``truth``; ``fail`` makes a vehicle inactive (it stops answering
commands). :func:`check_backend` is the conformance check every backend passes.

A backend also owns its capabilities, so that nothing compares backend names: what a scenario
must satisfy to fly on it (``check``, ``warnings``), and the envelope its planners plan in and
its setpoints are clamped to (``planning_types`` of a scenario; on a backend made for a
scenario, ``envelope()`` and ``planning_type(vehicle)``). :class:`ScenarioBound` gives those
two from ``planning_types``; :mod:`sitl_bridge.world.backends` is the one registry of backends
by name (a new backend is one module and one line there). :func:`check_capabilities` is the
conformance check of the capabilities, :func:`check_envelope` of the clamp."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from planners.model import VehicleType
from planners.records import Setpoint, Telemetry
from sitl_bridge.scenario import Scenario, ScenarioError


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
    default_link: str  # the link a run on this backend takes when none is given

    # ---------------------------------------------------------------- capabilities
    @classmethod
    def for_scenario(cls, scenario: Scenario) -> Backend:
        """A backend made for ``scenario`` (its origin, its vehicles' envelopes)."""

    @staticmethod
    def check(scenario: Scenario) -> None:
        """What a valid scenario must also satisfy on this backend (:class:`ScenarioError`,
        ``FILE: key.path: reason``, otherwise)."""

    @staticmethod
    def warnings(scenario: Scenario) -> list[str]:
        """One line per thing worth knowing before flying ``scenario`` here (it flies)."""

    @staticmethod
    def planning_types(scenario: Scenario) -> dict[int, VehicleType]:
        """The vehicle type (model (1) envelope: speed range, turn rate, lags) each vehicle's
        planner plans in on this backend, by vehicle id; setpoints are clamped to it."""

    def bind(self, scenario: Scenario) -> Backend:
        """This backend, made for ``scenario`` if it was made without one; returns itself."""

    def envelope(self) -> dict[int, VehicleType]:
        """``planning_types`` of the scenario this backend was made for."""

    def planning_type(self, vehicle: int) -> VehicleType:
        """``envelope()[vehicle]``."""

    def accepted_limits(self, vtype: VehicleType) -> tuple[float, float, float]:
        """``(v_min_mps, v_max_mps, turn_rate_max_dps)`` an aircraft of ``vtype`` itself accepts
        (what its MAVLink vehicle answers and DENIES by)."""

    # ---------------------------------------------------------------- simulation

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


class ScenarioBound:
    """``bind``, ``envelope`` and ``planning_type`` of a backend from its ``planning_types``
    and the scenario it was made for (``self.scenario``; ``None``: not made for one yet)."""

    scenario: Scenario | None = None
    _envelope: dict[int, VehicleType] | None = None

    @staticmethod
    def planning_types(scenario: Scenario) -> dict[int, VehicleType]:
        raise NotImplementedError

    def bind(self, scenario: Scenario) -> ScenarioBound:
        if self.scenario is not scenario:
            self.scenario = scenario
            self._envelope = None
        return self

    def envelope(self) -> dict[int, VehicleType]:
        if self.scenario is None:
            raise RuntimeError(
                f"{type(self).__name__} was made without a scenario: make it with "
                "for_scenario(scenario) or bind(scenario) before asking for its envelope"
            )
        if self._envelope is None:
            self._envelope = type(self).planning_types(self.scenario)
        return dict(self._envelope)

    def accepted_limits(self, vtype: VehicleType) -> tuple[float, float, float]:
        return vtype.v_min_mps, vtype.v_max_mps, vtype.turn_rate_max_dps

    def planning_type(self, vehicle: int) -> VehicleType:
        env = self.envelope()
        if vehicle not in env:
            raise KeyError(f"no vehicle {vehicle} in the scenario (vehicles: {sorted(env)})")
        return env[vehicle]


def check_capabilities(cls: type[Backend], scenario: Scenario) -> None:
    """Conformance check of a backend's capabilities on ``scenario`` (which the backend must
    accept): raises ``AssertionError`` naming the broken rule. Flies nothing."""
    for attr in ("name", "default_link"):
        if not isinstance(getattr(cls, attr, None), str):
            raise AssertionError(f"{cls.__name__}.{attr} is not a string")
    if cls.default_link not in ("direct", "mavlink"):
        raise AssertionError(f"default_link {cls.default_link!r} is not a link")
    try:
        result = cls.check(scenario)
    except ScenarioError as exc:
        raise AssertionError(f"check() refused the scenario given: {exc}") from None
    if result is not None:
        raise AssertionError("check() returns nothing (it raises ScenarioError)")
    lines = cls.warnings(scenario)
    if not isinstance(lines, list) or not all(isinstance(x, str) and x for x in lines):
        raise AssertionError("warnings() is not a list of lines")
    types = cls.planning_types(scenario)
    ids = [v.id for v in scenario.vehicles]
    if list(types) != ids:
        raise AssertionError("planning_types() is not one type per vehicle, in scenario order")
    for v in scenario.vehicles:
        vt = types[v.id]
        if not isinstance(vt, VehicleType):
            raise AssertionError(f"vehicle {v.id}: planning type is not a VehicleType")
        if not 0.0 < vt.v_min_mps < vt.v_max_mps or not vt.turn_rate_max_dps > 0.0:
            raise AssertionError(f"vehicle {v.id}: planning type {vt} is not an envelope")
        if not (vt.alpha_theta > 0.0 and vt.alpha_v > 0.0):
            raise AssertionError(f"vehicle {v.id}: planning type {vt} has no lags")
        if vt.airframe != scenario.vehicle_type(v).airframe:
            raise AssertionError(f"vehicle {v.id}: planning type flies another airframe")
    backend = cls.for_scenario(scenario)
    if backend.name != cls.name or backend.scenario is not scenario:  # type: ignore[attr-defined]
        raise AssertionError("for_scenario() did not make a backend for the scenario")
    if backend.envelope() != types:
        raise AssertionError("envelope() is not planning_types() of its scenario")
    if any(backend.planning_type(i) != types[i] for i in ids):
        raise AssertionError("planning_type(vehicle) is not envelope()[vehicle]")
    env = backend.envelope()
    env.clear()  # a copy: the caller cannot change the backend's envelope
    if backend.envelope() != types:
        raise AssertionError("envelope() hands out its own dictionary")
    if cls().bind(scenario).envelope() != types:  # type: ignore[call-arg]
        raise AssertionError("bind(scenario) does not give the scenario's envelope")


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


def check_envelope(backend: Backend, vehicles: Sequence[VehicleInit], hold_s: float = 20.0) -> None:
    """Conformance check of the clamp: a backend made for a scenario (``vehicles`` its starts)
    holds every vehicle's speed within its ``envelope()`` (2 % margin) however far outside it
    the setpoints ask; raises ``AssertionError`` naming the vehicle. Flies ``2 * hold_s``."""
    env = backend.envelope()
    backend.reset(vehicles)
    for factor, bound in ((3.0, "v_max_mps"), (0.3, "v_min_mps")):
        backend.apply([Setpoint(v.vehicle, v.heading_deg, factor * getattr(env[v.vehicle], bound),
                                v.altitude_m) for v in vehicles])  # fmt: skip
        backend.advance(hold_s)
        for t in backend.truth():
            vt = env[t.vehicle]
            if not 0.98 * vt.v_min_mps <= t.airspeed_mps <= 1.02 * vt.v_max_mps:
                raise AssertionError(
                    f"vehicle {t.vehicle} flies {t.airspeed_mps:.1f} m/s after {hold_s:g} s of a "
                    f"{factor:g} x {bound} setpoint, outside its envelope "
                    f"[{vt.v_min_mps:g}, {vt.v_max_mps:g}] m/s"
                )
