"""The ``mavlink`` link of a run: the vehicle side and the planner side in one process, talking
real MAVLink 2 over loopback UDP (the same classes ``serve`` and ``plan`` run apart).

Lockstep (the default): :meth:`MavlinkLink.to_planner` and :meth:`MavlinkLink.to_world` return
only once every datagram the other side sent has been read (counted per socket pair), so
simulated time advances only after the step's telemetry and commands have crossed, and a run is
deterministic. Without lockstep (``run --realtime``) each side reads what has arrived."""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from typing import Any

from planners.model import VehicleType
from planners.records import Setpoint, Telemetry
from sitl_bridge.envelope import planning_envelope
from sitl_bridge.frames import FlatEarth
from sitl_bridge.impair import Impairment, ImpairSpec, impairment_counts
from sitl_bridge.mavlink.codec import PLANNER_SYSID, TlogWriter, wait_readable
from sitl_bridge.mavlink.ground import GroundStation
from sitl_bridge.mavlink.signing import Signing
from sitl_bridge.mavlink.vehicle import VehicleServer
from sitl_bridge.world.world import World

LOCKSTEP_TIMEOUT_S = 5.0  # wall time to wait for a datagram in lockstep before giving up


class LinkError(RuntimeError):
    """Lockstep could not complete (datagrams lost on loopback, or a socket failed)."""


class MavlinkLink:
    name = "mavlink"

    def __init__(
        self,
        world: World,
        gcs: Sequence[str] = (),
        tlog: str | os.PathLike[str] | None = None,
        lockstep: bool = True,
        heartbeat_timeout_s: float = 3.0,
        base_port: int = 0,
        impair: ImpairSpec | str | None = None,
        outages: dict[int, tuple[float, float]] | None = None,
        allow_sysids: Sequence[int] = (PLANNER_SYSID,),
        signing_key: bytes | None = None,
        envelope: Mapping[int, VehicleType] | None = None,
    ) -> None:
        """``outages``: vehicle -> (from, until) simulated seconds during which its link is cut
        both ways (fault injection, the world's: :meth:`World.cut_link`; the aircraft flies
        on). ``envelope``: the planning envelope the ground station clamps setpoints to and
        plans turn limits with (default :func:`sitl_bridge.envelope.planning_envelope`).
        ``signing_key``: both sides sign
        what they send and act only on correctly signed, fresh frames (each side with its own
        signing state, as two machines would)."""
        self.world = world
        self.lockstep = lockstep
        for vid, (t0, t1) in (outages or {}).items():
            world.cut_link(vid, t0, t1)
        if envelope is None:
            envelope = planning_envelope(world.scenario, world.name)
        self._tlog = TlogWriter(tlog) if tlog is not None else None
        try:
            self.vehicles = VehicleServer(
                world,
                gcs,
                self._tlog,
                base_port,
                allow_sysids=(PLANNER_SYSID, *allow_sysids),
                signing=None if signing_key is None else Signing(signing_key),
            )
            sc = world.scenario
            self.ground = GroundStation(
                FlatEarth(sc.origin.lat_deg, sc.origin.lon_deg),
                sc.origin.alt_m,
                envelope,
                [self.vehicles.address(v) for v in self.vehicles.systems],
                heartbeat_timeout_s=heartbeat_timeout_s,
                shared_clock=True,
                signing=None if signing_key is None else Signing(signing_key),
            )
            ours = [e.address for e in self.ground.endpoints]  # lockstep counts on these
            for ep in self.vehicles.endpoints.values():
                ep.pin(*ours)
                for g in self.ground.endpoints:
                    g.pin(ep.address)
            self.impair = ImpairSpec.of(impair)
            if self.impair is not None:  # one generator a direction, from the scenario seed
                self.vehicles.impairment = Impairment(self.impair, world.scenario.seed, 0)
                self.ground.impairment = Impairment(self.impair, world.scenario.seed, 1)
            self._closed = False
            self._vehicle_endpoints = list(self.vehicles.endpoints.values())
            # connect: the ground's heartbeat makes it a peer of every vehicle
            self.ground.heartbeat(world.time_s)
            self.to_world()
        except BaseException:
            if self._tlog is not None:
                self._tlog.abort()
            for side in ("vehicles", "ground"):
                if hasattr(self, side):
                    getattr(self, side).close()
            raise

    # ------------------------------------------------------------------ lockstep sync
    def _sync(self, senders: list, receivers: list, poll) -> None:
        """``poll(endpoints, counts)`` reads those endpoints; in lockstep until every datagram
        the senders sent them has been read (only the endpoints still owed one are read, and
        on each only as many as it is owed)."""
        if not self.lockstep:
            poll(receivers, None)
            return
        deadline = None
        first = True
        while True:
            waiting, counts = [], []
            for r in receivers:
                got, at = r.rx, r.address
                owed = 0
                for s in senders:
                    d = s.tx.get(at, 0) - got.get(s.address, 0)
                    if d > 0:
                        owed += d
                if owed:
                    waiting.append(r)
                    counts.append(owed)
            if not waiting:
                return
            if not first:
                now = time.monotonic()
                deadline = deadline or now + LOCKSTEP_TIMEOUT_S
                if now > deadline:
                    raise LinkError(
                        f"lockstep: datagrams did not arrive within {LOCKSTEP_TIMEOUT_S} s"
                    )
                wait_readable(waiting, 0.05)
            first = False
            poll(waiting, counts)

    # ------------------------------------------------------------------ the Link interface
    def to_planner(self) -> None:
        self.vehicles.publish()
        t = self.world.time_s
        self._sync(
            self._vehicle_endpoints,
            self.ground.endpoints,
            lambda eps, counts: self.ground.poll(t, eps, counts),
        )
        if self.impair is not None:
            self.ground.poll(t, [])  # what the impaired link hands on now

    def telemetry(self, time_s: float) -> list[Telemetry]:
        return self.ground.telemetry(time_s)

    def send(self, setpoints: Sequence[Setpoint], time_s: float) -> None:
        self.ground.heartbeat(time_s)
        self.ground.command(setpoints, time_s)

    def to_world(self) -> None:
        self._sync(self.ground.endpoints, self._vehicle_endpoints, self.vehicles.poll)
        if self.vehicles.gcs or self.impair is not None:  # ground stations' commands, and
            self.vehicles.poll([])  # what the impaired link hands on now

    def stats(self) -> dict[str, Any]:
        """:data:`sitl_bridge.link.STATS_KEYS`, the keys of every link. Here telemetry samples
        are the GLOBAL_POSITION_INT the ground station took in, setpoints are guided commands
        (COMMAND_INT, sent on a change, a refresh or a retry; delivered: those the vehicles
        handled; cut: commands that arrived during the vehicle's link outage; lost: commands
        in the datagrams the impairment lost toward the vehicles), ``telemetry_cut`` the steps
        of a vehicle's telemetry an outage held back, the impairment counts are of datagrams.
        ``own``: the
        ground station's counters (``ground_*``), the vehicles' (``vehicles_*``) and
        ``tlog_frames``."""
        ground, vehicles = self.ground.counts(), self.vehicles.stats()
        own = {f"ground_{k}": v for k, v in ground.items()}
        own.update({f"vehicles_{k}": v for k, v in vehicles.items()})
        if self._tlog is not None:
            own["tlog_frames"] = self._tlog.frames
        imp = self.impair  # its delay is the latency (and any delay= of --impair)
        return {
            "link": self.name, "latency_s": 0.0 if imp is None else imp.delay,
            "impair": None if imp is None else str(imp),
            "telemetry_samples": ground["positions"],
            "telemetry_cut": self.vehicles.telemetry_cut,
            "setpoints_sent": ground["commands_sent"],
            "setpoints_delivered": vehicles["commands"],
            "setpoints_cut": self.vehicles.commands_cut,
            "setpoints_lost": self.vehicles.commands_lost,
            **impairment_counts(self.vehicles.impairment if imp else None,
                                self.ground.impairment if imp else None),
            "own": own,
        }  # fmt: skip

    def close(self, ok: bool = True) -> None:
        if self._closed:
            return
        self._closed = True
        self.vehicles.close()
        self.ground.close()
        if self._tlog is not None:
            if ok:
                self._tlog.close()
            else:
                self._tlog.abort()
