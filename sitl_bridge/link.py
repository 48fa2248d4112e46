"""How setpoints and telemetry travel between the planner side and the world.

One small interface, two implementations:

- ``direct``: in-process calls. The planner side reads the world's ground truth as telemetry
  (exact, no delay by default; a lost vehicle says ``active=False`` at once) and its setpoints
  reach the backend clamped to the planning envelope; with ``latency_s`` or an impairment
  (:mod:`sitl_bridge.impair`, the same as the MAVLink link's) both directions are queued in
  simulated time.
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
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any, Protocol

from planners.records import Setpoint, Telemetry
from sitl_bridge.envelope import Envelope, clamp, planning_envelope
from sitl_bridge.impair import Impairment, ImpairSpec, impairment_counts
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
        """Counters of the link: the keys of :data:`STATS_KEYS`, the same on every link (the
        link's own counters under ``own``)."""

    def close(self, ok: bool = True) -> None:
        """End the link (``ok`` False: the run failed; nothing half-written is left)."""


STATS_KEYS = (
    "link", "latency_s", "impair", "telemetry_samples", "telemetry_cut", "setpoints_sent",
    "setpoints_delivered", "setpoints_cut", "setpoints_lost", "to_vehicles_lost",
    "to_vehicles_duplicated", "to_vehicles_reordered", "to_planner_lost",
    "to_planner_duplicated", "to_planner_reordered", "own",
)  # fmt: skip
"""The keys of :meth:`Link.stats` on every link, in this order (``summary.json``'s
``link_stats``; docs/cli.md, "Output files", says what each counts on each link)."""


class DirectLink:
    """In-process: the planner reads ground truth; setpoints reach the backend clamped to the
    planning envelope (:func:`sitl_bridge.envelope.clamp`, as the MAVLink ground station does).

    ``latency_s`` each way and ``impair`` (an :class:`~sitl_bridge.impair.ImpairSpec` or its
    text), in simulated time: each vehicle's telemetry sample and each batch of setpoints goes
    through an :class:`~sitl_bridge.impair.Impairment` (one a direction, seeded by the scenario
    seed, as on the MAVLink link), delayed by ``latency_s`` plus the impairment's delay and
    jitter, lost, duplicated or reordered. The planner side then sees each vehicle's newest
    sample that has arrived (nothing before the first), inactive once nothing has arrived from
    it for ``heartbeat_timeout_s`` (as the ground station judges liveness), and setpoints take
    effect when they arrive. A vehicle whose link the world has cut
    (:meth:`World.link_cut <sitl_bridge.world.world.World.link_cut>`) is reported with its last
    telemetry before the cut and ``active=False``, and setpoints for it are dropped. Without
    latency and impairment (the default) nothing is queued: the planner reads the truth."""

    name = "direct"

    def __init__(
        self,
        world: World,
        latency_s: float = 0.0,
        envelope: Envelope | None = None,
        impair: ImpairSpec | str | None = None,
        heartbeat_timeout_s: float = 3.0,
    ) -> None:
        self._world = world
        self.latency_s = float(latency_s)
        if not (math.isfinite(self.latency_s) and self.latency_s >= 0.0):
            raise ValueError(f"latency_s: seconds >= 0, got {latency_s!r}")
        self._envelope = (
            planning_envelope(world.scenario, world.name) if envelope is None else envelope
        )
        self.impair = ImpairSpec.of(impair)
        self.timeout_s = float(heartbeat_timeout_s)
        self.carried = ImpairSpec.of(self.impair, self.latency_s)  # what the link does, latency too
        # latency or impairment: both directions queued (one generator a direction)
        self._to_vehicles = self._to_planner = None
        if self.carried is not None:
            seed = world.scenario.seed
            self._to_vehicles = Impairment(self.carried, seed, 0)
            self._to_planner = Impairment(self.carried, seed, 1)
        self._order = [v.vehicle for v in world.starts]
        self._view: dict[int, Telemetry] = {}  # the newest sample arrived, by vehicle
        self._heard: dict[int, float] = {}  # when something last arrived from it
        self._pending: deque[tuple[float, tuple[Setpoint, ...]]] = deque()
        self._last: dict[int, Telemetry] = {}  # what crossed last, by vehicle (outages)
        self._samples = self._telemetry_cut = 0
        self._sent = self._delivered = self._dropped = self._lost = 0

    def to_planner(self) -> None:
        imp = self._to_planner
        if imp is None:
            return
        w = self._world
        t = w.time_s
        for tr in w.truth():
            if w.outages and w.link_cut(tr.vehicle, t):
                self._telemetry_cut += 1
                continue
            imp.push(tr.telemetry(), t)

    def telemetry(self, time_s: float) -> list[Telemetry]:
        w = self._world
        if self._to_planner is not None:
            return self._carried_telemetry(time_s)
        now = [t.telemetry() for t in w.truth()]
        if not w.outages:
            self._samples += len(now)
            return now
        out = []
        for tm in now:
            if w.link_cut(tm.vehicle, time_s):
                self._telemetry_cut += 1
                last = self._last.get(tm.vehicle)
                if last is not None:
                    out.append(replace(last, active=False))
                continue
            self._samples += 1
            self._last[tm.vehicle] = tm
            out.append(tm)
        return out

    def _carried_telemetry(self, time_s: float) -> list[Telemetry]:
        view, heard = self._view, self._heard
        for tm in self._to_planner.due(time_s):
            self._samples += 1
            heard[tm.vehicle] = time_s  # anything that arrives counts for liveness
            old = view.get(tm.vehicle)
            if old is None or tm.time_s >= old.time_s:  # a late, older sample does not
                view[tm.vehicle] = tm
        w = self._world
        out = []
        for vid in self._order:
            tm = view.get(vid)
            if tm is None:
                continue
            alive = time_s - heard[vid] <= self.timeout_s + 1e-9
            if tm.active and (not alive or (w.outages and w.link_cut(vid, time_s))):
                tm = replace(tm, active=False)
            out.append(tm)
        return out

    def send(self, setpoints: Sequence[Setpoint], time_s: float) -> None:
        sps = tuple(clamp(setpoints, self._envelope))
        self._sent += len(sps)
        imp = self._to_vehicles
        if imp is None:
            self._pending.append((time_s, sps))
            return
        lost = imp.lost
        imp.push(sps, time_s)
        if imp.lost > lost:
            self._lost += len(sps)

    def to_world(self) -> None:
        w = self._world
        if self._to_vehicles is not None:
            for sps in self._to_vehicles.due(w.time_s):
                self._deliver(sps)
            return
        while self._pending and self._pending[0][0] <= w.time_s + 1e-9:
            self._deliver(self._pending.popleft()[1])

    def _deliver(self, sps: tuple[Setpoint, ...]) -> None:
        w = self._world
        if w.outages:
            kept = tuple(sp for sp in sps if not w.link_cut(sp.vehicle))
            self._dropped += len(sps) - len(kept)
            sps = kept
        self._delivered += len(sps)
        w.apply(sps)

    def stats(self) -> dict[str, Any]:
        """:data:`STATS_KEYS`: here samples and setpoints are the records themselves; the
        impairment counts are of samples (toward the planner) and setpoint batches (toward the
        vehicles); ``impair`` the spec applied (its delay includes ``latency_s``), as on the
        mavlink link; ``own`` is empty."""
        return {
            "link": self.name, "latency_s": 0.0 if self.carried is None else self.carried.delay,
            "impair": None if self.carried is None else str(self.carried),
            "telemetry_samples": self._samples, "telemetry_cut": self._telemetry_cut,
            "setpoints_sent": self._sent, "setpoints_delivered": self._delivered,
            "setpoints_cut": self._dropped, "setpoints_lost": self._lost,
            **impairment_counts(self._to_vehicles, self._to_planner),
            "own": {},
        }  # fmt: skip

    def close(self, ok: bool = True) -> None:
        pass


def make_link(
    name: str,
    world: World,
    envelope: Envelope | None = None,
    outages: Mapping[int, tuple[float, float]] | None = None,
    **options: Any,
) -> Link:
    """The link ``name`` over ``world``; ``envelope``: the planning envelope its setpoints are
    clamped to (default :func:`~sitl_bridge.envelope.planning_envelope`); ``outages``: link
    outages, which become the world's faults (:meth:`World.cut_link`); ``options``: the
    link's own (direct: ``latency_s``, ``impair``, ``heartbeat_timeout_s``; mavlink: those of
    :class:`~sitl_bridge.mavlink.link.MavlinkLink`)."""
    for vid, (t0, t1) in (outages or {}).items():
        world.cut_link(vid, t0, t1)
    if name == "direct":
        extra = set(options) - {"latency_s", "impair", "heartbeat_timeout_s"}
        if extra:
            raise ValueError(
                f"the direct link takes only latency_s, impair and heartbeat_timeout_s, got "
                f"{sorted(extra)}"
            )
        return DirectLink(world, envelope=envelope, **options)
    if name == "mavlink":
        from sitl_bridge.mavlink.link import MavlinkLink

        return MavlinkLink(world, envelope=envelope, **options)
    raise ValueError(f"unknown link {name!r}; choose from {LINKS}")


def check_link(
    link: Link, world: World, dt_s: float = 0.05, steps: int = 60, latency_s: float = 0.0
) -> None:
    """Conformance check (as Gymnasium's ``env_checker``) of a link with ``latency_s`` each way,
    over ``steps`` lockstep steps: once the link has had time to connect, every vehicle of
    ``world`` appears in its telemetry, active, within what a step and the latency of staleness
    explain of the truth; a setpoint for the first vehicle (a 90-degree turn, at a speed above
    its planning envelope) reaches it ``latency_s`` after it was sent (within a step), with the
    speed clamped to the envelope (:func:`~sitl_bridge.envelope.planning_envelope`, the same on
    every link), and turns it. Raises ``AssertionError`` naming the broken rule."""
    first = world.starts[0]
    vt = planning_envelope(world.scenario, world.name)[first.vehicle]
    turn = Setpoint(first.vehicle, (first.heading_deg + 90.0) % 360.0, vt.v_max_mps + 40.0,
                    first.altitude_m)  # fmt: skip
    settle = 3.0 * latency_s + 2.0 * dt_s  # discovery and the first telemetry, both ways
    course0 = None
    sent_s = delivered_s = None
    for _ in range(steps):
        t = world.time_s
        link.to_planner()
        view = {tm.vehicle: tm for tm in link.telemetry(t)}
        truth = {tr.vehicle: tr for tr in world.truth()}
        if t >= settle - 1e-9:
            if set(view) != set(truth):
                raise AssertionError(f"telemetry has vehicles {sorted(view)}, not {sorted(truth)}")
            for vid, tm in view.items():
                tr = truth[vid]
                err = math.hypot(tm.x_m - tr.x_m, tm.y_m - tr.y_m)
                if err > 2.0 * tr.airspeed_mps * (dt_s + latency_s) + 1.0:
                    raise AssertionError(f"vehicle {vid}: telemetry {err:.1f} m from the truth")
                if not tm.active:
                    raise AssertionError(f"vehicle {vid} is reported inactive")
            if sent_s is None:
                sent_s = t
                course0 = truth[first.vehicle].course_deg
        if sent_s is not None:
            link.send([turn], t)
        link.to_world()
        got = world.commanded(first.vehicle)
        if delivered_s is None and got is not None:
            if abs((got.heading_deg - turn.heading_deg + 180.0) % 360.0 - 180.0) > 0.01:
                raise AssertionError(f"the setpoint arrived with heading {got.heading_deg:.3f}, "
                                     f"not {turn.heading_deg:.3f}")  # fmt: skip
            delivered_s = world.time_s
        world.advance(dt_s)
    if sent_s is None:
        raise AssertionError(f"the link never showed every vehicle within {steps} steps")
    if delivered_s is None:
        raise AssertionError("the setpoint sent over the link never reached the vehicle")
    if not sent_s + latency_s - 1e-6 <= delivered_s <= sent_s + latency_s + dt_s + 1e-6:
        raise AssertionError(f"a setpoint sent at {sent_s:.3f} s arrived at {delivered_s:.3f} s, "
                             f"not {latency_s:g} s later")  # fmt: skip
    got = world.commanded(first.vehicle)
    if got is None or abs(got.speed_mps - vt.v_max_mps) > 1e-3:
        speed = None if got is None else round(got.speed_mps, 3)
        raise AssertionError(f"a speed above the envelope arrived as {speed} m/s, not clamped to "
                             f"{vt.v_max_mps:g}")  # fmt: skip
    turned = (world.truth()[0].course_deg - course0 + 180.0) % 360.0 - 180.0
    if not 2.0 < turned <= 90.0:
        raise AssertionError(f"a 90-degree heading setpoint over the link turned {turned:.1f} deg")
