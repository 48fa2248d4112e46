"""Typed, frozen records that cross the boundary between planners and the bridge: setpoints
and telemetry, the planner settings, and the events and attempts of a run. The vehicle side
(world, referee, MAVLink vehicles, ``serve``) imports them from here, never from
:mod:`planners.strategy`, so that it does not load CasADi.

Units are in the names; headings here are compass degrees (0 = north, clockwise), as on MAVLink
and in scenario files. Planners convert with :mod:`planners.model`'s two functions only."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from planners.model import VehicleType


@dataclass(frozen=True)
class Setpoint:
    """What a planner asks one vehicle to fly."""

    vehicle: int
    heading_deg: float
    speed_mps: float
    altitude_m: float


@dataclass(frozen=True)
class Telemetry:
    """What the bridge reports of one vehicle."""

    vehicle: int
    time_s: float
    x_m: float
    y_m: float
    altitude_m: float
    heading_deg: float
    speed_mps: float
    active: bool = True


ALLOCATION_POLICIES = ("paper", "schedule-search")  # planner.allocation (planners.schedule)


@dataclass(frozen=True)
class StrategyConfig:
    """Planner settings: the scenario file's ``planner:`` section (defaults: Table IV and the
    design's), plus internal knobs that the file does not expose."""

    formulation: str = "default"
    allocation: str = "paper"  # ALLOCATION_POLICIES: paper (steps 1-6), schedule-search
    n_p: int = 5
    p: int = 10
    loiter_radius_m: float = 1500.0
    capture_radius_m: float = 50.0
    simultaneity_tolerance_s: float = 1.0
    replan_period_s: float = 1.0
    max_time_s: float = 3600.0  # the run's guard (used by the runner)
    control_period_s: float = 0.05  # how long each setpoint is held (0: continuously updated)
    final_approach_s: float = 2.0  # no re-solve closer to the arrival than this
    terminal_s: float = 4.0  # home on the target (course to it) in the last seconds
    terminal_max_error_deg: float = 30.0  # ... when the target is this close to the nose
    replan_miss_m: float = 1.0  # re-solve only when the plan, from the current state, misses more
    attempt_grace_s: float = 20.0  # an attempt fails if a member has not arrived this long after
    early_pass_s: float = 10.0  # a pass this long before the group's time is not its arrival
    max_slip_s: float = 60.0  # an attempt whose group time moved later than this has failed
    parallel_tasks: int = 1  # how many tasks step (i) is split into for the map callable
    # whether decisions and replans may wait on IPOPT (the default formulation's NLP) where
    # Newton verifies no optimum; False (a decision never waits on IPOPT; docs/planners.md):
    # the best verified feasible plan goes out, and Newton refines it at the next replan.
    # (The paper's formulation is IPOPT itself, and ignores this.)
    ipopt: bool = False
    # Newton from at most this many cold starts in a decision's Problem 2 (then, without IPOPT,
    # the best verified feasible plan); a replan tries them all
    decision_starts: int = 2


@dataclass(frozen=True)
class VehicleSetup:
    vehicle: int
    vtype: VehicleType
    altitude_m: float


# --------------------------------------------------------------------------- events


@dataclass(frozen=True)
class Arrival:
    time_s: float
    vehicle: int
    target: int
    miss_m: float


@dataclass(frozen=True)
class VehicleLost:
    """The telemetry says the vehicle is not the planners' (lost, silent, or taken over by a
    ground station)."""

    time_s: float
    vehicle: int


@dataclass(frozen=True)
class VehicleBack:
    """A vehicle reported inactive is the planners' again: it is free for allocation."""

    time_s: float
    vehicle: int


@dataclass(frozen=True)
class Decision:
    """One allocation-and-control decision; ``compute_s`` is its wall time (the paper's figure
    of merit)."""

    time_s: float
    compute_s: float
    assignments: tuple[tuple[int, tuple[int, ...], float], ...]  # (target, vehicles, arrival)
    loiter: tuple[tuple[int, int], ...]
    unallocated: tuple[int, ...]


@dataclass(frozen=True)
class Replan:
    time_s: float
    vehicle: int
    compute_s: float
    status: str
    group_time_s: float


@dataclass(frozen=True)
class AttemptRecord:
    """One engagement attempt, as ``summary.json`` lists it."""

    target: int
    vehicles: tuple[int, ...]
    assigned_at_s: float
    planned_arrival_s: float
    arrivals_s: tuple[tuple[int, float], ...]
    miss_m: tuple[tuple[int, float], ...]
    spread_s: float | None
    engaged: bool
    reason: str = ""

    @classmethod
    def judged(cls, att: OpenAttempt, engaged: bool, reason: str) -> AttemptRecord:
        """The record of an attempt, closed, from its arrivals and misses by vehicle (the spread
        when every member arrived): the strategy's view and the referee's alike."""
        arrivals = att.arrivals
        spread = None
        if len(arrivals) == len(att.members):
            spread = max(arrivals.values()) - min(arrivals.values())
        return cls(
            att.target, att.members, att.assigned_at_s, att.planned_arrival_s,
            tuple(sorted(arrivals.items())), tuple(sorted(att.misses.items())), spread, engaged,
            reason,
        )  # fmt: skip


class OpenAttempt(Protocol):
    """What :meth:`AttemptRecord.judged` reads of an attempt still open."""

    target: int
    members: tuple[int, ...]
    assigned_at_s: float
    planned_arrival_s: float
    arrivals: dict[int, float]
    misses: dict[int, float]


@dataclass(frozen=True)
class StepOutput:
    setpoints: tuple[Setpoint, ...]
    events: tuple[object, ...]
    done: bool
