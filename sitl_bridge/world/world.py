"""The simulator side of a run: a backend flying the aircraft, the referee judging from ground
truth, and the world's faults.

Faults are the world's: the scenario's ``faults:`` fire at their times (one at 0 s precedes any
decision), each vehicle's ``fault_probability`` is drawn at every arrival the referee records
for it (in time order, from the one generator seeded by the scenario seed), and a backend may
lose a vehicle by itself (fuel). A lost vehicle stops answering; the planner side hears of it
only through its link.

Vehicles a ground station took out of the planners' hands (LOITER, RTL, or a go-to point in
GUIDED) are flown by the world itself: :meth:`World.take` gives a vehicle a circle, which it
follows by feedback until it is handed back (:meth:`World.give_back`); planner setpoints for it
are ignored meanwhile. Every such takeover is recorded (:attr:`World.takeovers`): the outputs
show the vehicle as taken by a ground station, not as lost. A LOITER or RTL ends the open
attempts the vehicle has not arrived for (the planners release it); a go-to does not (the
planners' next command takes the vehicle back, as on ArduPlane)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from planners import guidance
from planners.model import State, compass_deg_to_theta, theta_to_compass_deg
from planners.records import Setpoint
from sitl_bridge.scenario import Scenario
from sitl_bridge.world.backends import BACKENDS as BACKENDS  # re-exported: runner, runspec
from sitl_bridge.world.backends import make_backend
from sitl_bridge.world.base import Backend, VehicleInit, VehicleTruth
from sitl_bridge.world.referee import Pass, Referee, RefereeRules


@dataclass(frozen=True)
class Takeover:
    """A ground station flew ``vehicle`` in ``mode`` (LOITER, RTL, or GUIDED for a go-to point)
    from ``from_s`` until ``until_s`` (None: still at the end)."""

    vehicle: int
    mode: str
    from_s: float
    until_s: float | None = None


# modes in which the planners release a vehicle (its open attempt fails)
RELEASING_MODES = ("LOITER", "RTL")


@dataclass(frozen=True)
class Fault:
    vehicle: int
    time_s: float
    cause: str  # scheduled | arrival | backend


def starts(scenario: Scenario) -> tuple[VehicleInit, ...]:
    return tuple(
        VehicleInit(v.id, scenario.vehicle_type(v), v.x_m, v.y_m, v.heading_deg, v.speed_mps,
                    v.altitude_m)
        for v in scenario.vehicles
    )  # fmt: skip


class World:
    """Backend + referee + faults. ``backend`` may be a name or a ready backend (tests)."""

    def __init__(
        self,
        scenario: Scenario,
        backend: str | Backend = "kinematic",
        on_fault: Callable[[Fault], None] | None = None,
        outages: Mapping[int, tuple[float, float]] | None = None,
    ) -> None:
        """``outages``: vehicle -> (from, until) simulated seconds its link is cut (a fault:
        the aircraft flies on, nothing crosses either way, on any link; :meth:`cut_link`)."""
        self.scenario = scenario
        self.backend = (
            make_backend(backend, scenario) if isinstance(backend, str) else backend.bind(scenario)
        )
        self.name = self.backend.name
        self.starts = starts(scenario)
        self.backend.reset(self.starts)
        cfg = scenario.planner
        self.referee = Referee(
            [v.id for v in scenario.vehicles],
            [(t.id, t.x_m, t.y_m, t.required) for t in scenario.targets],
            RefereeRules(cfg.capture_radius_m, cfg.simultaneity_tolerance_s, cfg.early_pass_s),
        )
        self._truth = self.backend.truth()
        self.referee.start(np.array([[t.x_m, t.y_m] for t in self._truth]))
        self._rng = np.random.default_rng(scenario.seed)
        self._fault_p = {v.id: v.fault_probability for v in scenario.vehicles}
        self._scheduled = sorted((f.time_s, f.vehicle) for f in scenario.faults)
        self._vtype = {v.vehicle: v.vtype for v in self.starts}
        self._altitude = {v.vehicle: v.altitude_m for v in self.starts}
        self._circles: dict[int, guidance.Circle] = {}
        self._taken: dict[int, int] = {}  # vehicle -> index of its open takeover
        self.takeovers: list[Takeover] = []
        self.faults: list[Fault] = []
        self._lost: set[int] = set()
        self._on_fault = on_fault
        self.outages: dict[int, tuple[float, float]] = {}
        for vid, (t0, t1) in (outages or {}).items():
            self.cut_link(vid, t0, t1)
        self._commanded: dict[int, Setpoint] = {}

    # ------------------------------------------------------------------ state
    @property
    def time_s(self) -> float:
        return self.backend.time_s

    def truth(self) -> list[VehicleTruth]:
        """Ground truth now (refreshed by :meth:`advance` and :meth:`fail`)."""
        return self._truth

    def truth_of(self, vehicle: int) -> VehicleTruth | None:
        return next((tr for tr in self._truth if tr.vehicle == vehicle), None)

    def lost(self, vehicle: int) -> bool:
        return vehicle in self._lost

    # ------------------------------------------------------------------ faults
    def fail(self, vehicle: int, time_s: float, cause: str) -> None:
        if vehicle in self._lost:
            return
        self._lost.add(vehicle)
        self._circles.pop(vehicle, None)
        k = self._taken.pop(vehicle, None)
        if k is not None:
            self.takeovers[k] = replace(self.takeovers[k], until_s=time_s)
        if cause != "backend":
            self.backend.fail(vehicle)
        fault = Fault(vehicle, time_s, cause)
        self.faults.append(fault)
        self.referee.lost(vehicle, time_s)
        self._truth = self.backend.truth()
        if self._on_fault is not None:
            self._on_fault(fault)

    def cut_link(self, vehicle: int, from_s: float, until_s: float) -> None:
        """Fault injection: ``vehicle``'s link is cut from ``from_s`` until ``until_s`` (it
        flies on; its telemetry does not reach the planner side, nor the planner's commands
        it). Either link asks :meth:`link_cut`."""
        self.outages[vehicle] = (float(from_s), float(until_s))

    def link_cut(self, vehicle: int, time_s: float | None = None) -> bool:
        """Whether ``vehicle``'s link is cut at ``time_s`` (default now)."""
        window = self.outages.get(vehicle)
        if window is None:
            return False
        t = self.time_s if time_s is None else time_s
        return window[0] <= t < window[1]

    def commanded(self, vehicle: int) -> Setpoint | None:
        """The last setpoint that reached ``vehicle`` from the planner side or a ground station
        (what a link delivered: the conformance check compares links by it)."""
        return self._commanded.get(vehicle)

    def begin_step(self) -> None:
        """Fire the scheduled faults that are due now."""
        t = self.time_s
        while self._scheduled and self._scheduled[0][0] <= t + 1e-9:
            t_fault, vid = self._scheduled.pop(0)
            self.fail(vid, t_fault, "scheduled")

    # ------------------------------------------------------------------ flying
    def apply(self, setpoints: Sequence[Setpoint]) -> None:
        """Setpoints from the planner side (ignored for lost vehicles and for vehicles the world
        flies itself)."""
        ok = [
            sp
            for sp in setpoints
            if sp.vehicle not in self._circles and sp.vehicle not in self._lost
        ]
        for sp in ok:
            self._commanded[sp.vehicle] = sp
        self.backend.apply(ok)

    def fly_circle(self, vehicle: int, circle: guidance.Circle | None) -> None:
        """Fly ``vehicle`` round ``circle`` by feedback (None: hand it back to the planners,
        holding its present course and speed until they command it)."""
        if circle is None:
            self._circles.pop(vehicle, None)
            return
        self._circles[vehicle] = circle

    def circling(self, vehicle: int) -> bool:
        return vehicle in self._circles

    def take(self, vehicle: int, mode: str, circle: guidance.Circle) -> None:
        """A ground station took ``vehicle`` in ``mode`` (LOITER, RTL, GUIDED for a go-to): the
        world flies it round ``circle``; the takeover is recorded, and in LOITER or RTL its open
        attempts fail (the referee says why)."""
        if vehicle in self._lost:
            return
        self.fly_circle(vehicle, circle)
        t = self.time_s
        k = self._taken.get(vehicle)
        if k is not None:
            if self.takeovers[k].mode == mode:
                return
            self.takeovers[k] = replace(self.takeovers[k], until_s=t)
        self._taken[vehicle] = len(self.takeovers)
        self.takeovers.append(Takeover(vehicle, mode, t))
        if mode in RELEASING_MODES:
            self.referee.taken(vehicle, t, mode)

    def give_back(self, vehicle: int) -> None:
        """The ground station's takeover of ``vehicle`` ends: the planners' commands fly it
        again (it holds its present course and speed until they command it)."""
        self.fly_circle(vehicle, None)
        k = self._taken.pop(vehicle, None)
        if k is not None:
            self.takeovers[k] = replace(self.takeovers[k], until_s=self.time_s)

    def taken(self, vehicle: int) -> str | None:
        """The mode a ground station flies ``vehicle`` in, or None if it is the planners'."""
        k = self._taken.get(vehicle)
        return None if k is None else self.takeovers[k].mode

    def _fly_circles(self) -> None:
        sps = []
        for tr in self._truth:
            circle = self._circles.get(tr.vehicle)
            if circle is None or not tr.active:
                continue
            vt = self._vtype[tr.vehicle]
            st = State(tr.x_m, tr.y_m, compass_deg_to_theta(tr.course_deg), tr.airspeed_mps)
            theta_bar, v_bar = guidance.follow_circle(circle, st, vt)
            sps.append(
                Setpoint(tr.vehicle, theta_to_compass_deg(theta_bar), v_bar,
                         self._altitude[tr.vehicle])
            )  # fmt: skip
        self.backend.apply(sps)

    def set_altitude(self, vehicle: int, altitude_m: float) -> None:
        """The altitude a circling vehicle holds (a ground station's altitude command)."""
        self._altitude[vehicle] = altitude_m

    def advance(self, dt_s: float) -> list[Pass]:
        """Advance the world; returns the arrivals the referee recorded in it."""
        if self._circles:
            self._fly_circles()
        track = self.backend.advance(dt_s)
        t = self.time_s
        active = [tr.active for tr in self._truth]
        arrivals = self.referee.frames(track, t, active)
        self._truth = self.backend.truth()
        for tr in self._truth:  # lost on the backend's side (e.g. out of fuel on JSBSim)
            if not tr.active and tr.vehicle not in self._lost:
                self.fail(tr.vehicle, t, "backend")
        for p in arrivals:
            if p.vehicle not in self._lost and self._rng.random() < self._fault_p[p.vehicle]:
                self.fail(p.vehicle, p.time_s, "arrival")
        return arrivals
