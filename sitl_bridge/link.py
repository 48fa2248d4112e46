"""How setpoints and telemetry travel between the planner side and the world.

One small interface, two implementations:

- ``direct``: in-process calls. The planner side reads the world's ground truth as telemetry
  (exact, no delay; a lost vehicle says ``active=False`` at once) and its setpoints reach the
  backend unchanged.
- ``mavlink`` (:mod:`sitl_bridge.mavlink.link`): real MAVLink 2 over loopback UDP. Each aircraft
  is its own MAVLink system on its own socket (:mod:`sitl_bridge.mavlink.vehicle`); the planner
  side (:mod:`sitl_bridge.mavlink.ground`) discovers vehicles by heartbeat, builds its view from
  their telemetry, sends setpoints as ArduPlane guided commands and learns of a lost vehicle only
  from its silence.

A step of a run, for either link (the runner's loop)::

    link.to_planner()        # the world's telemetry crosses to the planner side
    link.telemetry(t)        # the planner side's view now
    link.send(setpoints, t)  # the planner side's commands
    link.to_world()          # ... cross to the vehicles
    world.advance(dt)

In lockstep, ``to_planner`` and ``to_world`` return only once everything sent has crossed, so
runs are deterministic. :func:`check_link` is the conformance check both pass."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

from planners.records import Setpoint, Telemetry
from sitl_bridge.world.world import World

LINKS = ("direct", "mavlink")


class Link(Protocol):
    name: str

    def to_planner(self) -> None:
        """Carry what the world has to say now (telemetry, acknowledgements) to the planner."""

    def telemetry(self, time_s: float) -> list[Telemetry]:
        """The planner side's view of every vehicle it knows, at its time ``time_s``; a vehicle
        it has lost (or that is not the planners' to command) has ``active=False``."""

    def send(self, setpoints: Sequence[Setpoint], time_s: float) -> None:
        """The planner side's setpoints."""

    def to_world(self) -> None:
        """Carry the planner side's commands to the vehicles."""

    def stats(self) -> dict[str, Any]:
        """Counters of the link (messages, commands, acknowledgements, retries, ...)."""

    def close(self, ok: bool = True) -> None:
        """End the link (``ok`` False: the run failed; nothing half-written is left)."""


class DirectLink:
    """In-process: the planner reads ground truth; setpoints reach the backend as they are."""

    name = "direct"

    def __init__(self, world: World) -> None:
        self._world = world
        self._pending: Sequence[Setpoint] = ()
        self._sent = 0

    def to_planner(self) -> None:
        pass

    def telemetry(self, time_s: float) -> list[Telemetry]:
        return [t.telemetry() for t in self._world.truth()]

    def send(self, setpoints: Sequence[Setpoint], time_s: float) -> None:
        self._pending = tuple(setpoints)
        self._sent += len(self._pending)

    def to_world(self) -> None:
        self._world.apply(self._pending)
        self._pending = ()

    def stats(self) -> dict[str, Any]:
        return {"setpoints": self._sent}

    def close(self, ok: bool = True) -> None:
        pass


def make_link(name: str, world: World, **options: Any) -> Link:
    if name == "direct":
        if options:
            raise ValueError(f"the direct link takes no options, got {sorted(options)}")
        return DirectLink(world)
    if name == "mavlink":
        from sitl_bridge.mavlink.link import MavlinkLink

        return MavlinkLink(world, **options)
    raise ValueError(f"unknown link {name!r}; choose from {LINKS}")


def check_link(link: Link, world: World, dt_s: float = 0.05, steps: int = 60) -> None:
    """Conformance check (as Gymnasium's ``env_checker``): over ``steps`` lockstep steps every
    vehicle of ``world`` appears in the link's telemetry, positions agree with ground truth
    within what a step of staleness explains, and a heading setpoint sent over the link turns
    the vehicle. Raises ``AssertionError`` naming the broken rule."""
    first = world.starts[0]
    turn = Setpoint(first.vehicle, (first.heading_deg + 90.0) % 360.0, first.speed_mps,
                    first.altitude_m)  # fmt: skip
    course0 = None
    for k in range(steps):
        t = world.time_s
        link.to_planner()
        view = {tm.vehicle: tm for tm in link.telemetry(t)}
        truth = {tr.vehicle: tr for tr in world.truth()}
        if k > 0:
            if set(view) != set(truth):
                raise AssertionError(f"telemetry has vehicles {sorted(view)}, not {sorted(truth)}")
            for vid, tm in view.items():
                tr = truth[vid]
                err = math.hypot(tm.x_m - tr.x_m, tm.y_m - tr.y_m)
                if err > 2.0 * tr.airspeed_mps * dt_s + 1.0:
                    raise AssertionError(f"vehicle {vid}: telemetry {err:.1f} m from the truth")
                if not tm.active:
                    raise AssertionError(f"vehicle {vid} is reported inactive")
        if course0 is None:
            course0 = truth[first.vehicle].course_deg
        link.send([turn], t)
        link.to_world()
        world.advance(dt_s)
    turned = (world.truth()[0].course_deg - course0 + 180.0) % 360.0 - 180.0
    if not 2.0 < turned <= 90.0:
        raise AssertionError(f"a 90-degree heading setpoint over the link turned {turned:.1f} deg")
