"""The vehicle side of the MAVLink link on UDP: every aircraft of the world is its own MAVLink
system (its behaviour: :mod:`sitl_bridge.mavlink.aircraft`), and this module is its server:
transport, routing by target sysid, who may command (allowed sysids, or signing), impairment on
arrival, and the .tlog.

Each vehicle listens on its own UDP endpoint and answers whoever sends to it (up to 8 peers);
``gcs`` endpoints are shared by all vehicles (one socket each, as a mavlink-router would), so a
ground station keyed on one address sees every sysid and its commands are routed by target
sysid."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from sitl_bridge.frames import FlatEarth
from sitl_bridge.impair import Impairment
from sitl_bridge.mavlink import fast
from sitl_bridge.mavlink.aircraft import (  # noqa: F401 (the aircraft's names, as before the split)
    ACCEPTED,
    DENIED,
    FAILED,
    ON_REQUEST,
    STREAMS,
    UNSUPPORTED,
    VehicleStats,
    VehicleSystem,
)
from sitl_bridge.mavlink.codec import (
    PLANNER_SYSID,
    Address,
    Endpoint,
    EndpointURL,
    TlogWriter,
    frames_of,
    mavlink,
    open_endpoint,
    parse_datagram,
)
from sitl_bridge.mavlink.signing import Signing
from sitl_bridge.world.world import World

MAX_WARNED = 1024  # (vehicle, stranger) pairs remembered as warned
COMMANDING = {
    "COMMAND_LONG", "COMMAND_INT", "SET_MODE", "PARAM_SET", "SET_POSITION_TARGET_GLOBAL_INT",
}  # fmt: skip
READ_ONLY_COMMANDS = {
    mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
}  # fmt: skip


def _commanding(msg: Any) -> bool:
    kind = msg.get_type()
    if kind in ("COMMAND_LONG", "COMMAND_INT"):
        return msg.command not in READ_ONLY_COMMANDS
    return kind in COMMANDING


def _messages(data: bytes) -> tuple[list[tuple[Any, bytes]], int]:
    """The messages of a datagram, each with its frame's bytes: the fast path for whole,
    unsigned frames of scalar messages, pymavlink for the rest (and for anything that is not
    cleanly framed)."""
    n = len(data)
    if n >= 12 and data[0] == 0xFD and n == 12 + data[1] + (13 if data[2] & 0x01 else 0):
        m = fast.message(data)  # one whole frame: the usual datagram
        if m is not None:
            return [(m, data)], 0
    frames, whole = frames_of(data)
    if not whole:
        msgs, bad = parse_datagram(data)
        return [(m, bytes(m.get_msgbuf())) for m in msgs], bad
    out: list[tuple[Any, bytes]] = []
    rest = []
    for frame in frames:
        m = fast.message(frame)
        if m is None:
            rest.append(frame)
        else:
            out.append((m, frame))
    bad = 0
    if rest:
        more, bad = parse_datagram(b"".join(rest))
        out += [(m, bytes(m.get_msgbuf())) for m in more]
    return out, bad


class VehicleServer:
    """All vehicles of a world on UDP: ``publish`` what is due, ``poll`` what has arrived.

    ``base_port`` 0: every endpoint on a port the system picks (tests, lockstep runs); else
    vehicle k (in scenario order) listens on ``base_port + 10 k``, as ArduPilot SITL instances
    are spaced."""

    def __init__(
        self,
        world: World,
        gcs: Sequence[str] = (),
        tlog: TlogWriter | None = None,
        base_port: int = 0,
        bind_host: str = "127.0.0.1",
        allow_sysids: Sequence[int] = (PLANNER_SYSID,),
        signing: Signing | None = None,
        limits: Mapping[int, tuple[float, float, float]] | None = None,
    ) -> None:
        """``signing``: every frame sent is signed, and only correctly signed, fresh frames
        received are acted on (the key, not the sysid, says who may command); without it,
        commands are taken only from ``allow_sysids``. ``limits``: vehicle -> (v_min_mps,
        v_max_mps, turn_rate_max_dps) each aircraft accepts (default
        :func:`sitl_bridge.envelope.flight_limits`). A link outage (no datagram either way)
        is the world's fault: :meth:`World.link_cut <sitl_bridge.world.world.World.link_cut>`."""
        self.world = world
        self.signing = signing
        sc = world.scenario
        self.frame = FlatEarth(sc.origin.lat_deg, sc.origin.lon_deg)
        self.tlog = tlog
        self.systems: dict[int, VehicleSystem] = {}
        self.endpoints: dict[int, Endpoint] = {}
        self.gcs: list[Endpoint] = []
        if limits is None:
            from sitl_bridge.envelope import flight_limits

            limits = flight_limits(world)
        try:
            for k, start in enumerate(world.starts):
                vid = start.vehicle
                lo, hi, turn = limits[vid]
                self.systems[vid] = VehicleSystem(
                    vid, world, self.frame, sc.origin.alt_m, lo, hi, turn,
                    sc.planner.loiter_radius_m, start.heading_deg % 360.0, start.speed_mps,
                    start.altitude_m,
                )  # fmt: skip
                port = 0 if base_port == 0 else base_port + 10 * k
                self.endpoints[vid] = Endpoint((bind_host, port))
            for url in gcs:
                self.gcs.append(open_endpoint(EndpointURL.parse(url), bind_host))
        except BaseException:
            self.close()
            raise
        # vehicle -> the destinations it has greeted (only those it still streams to: bounded
        # by the peer tables)
        self._announced: dict[int, set[Address]] = {}
        self._streamed: dict[int, tuple[Address, ...]] = {}  # the destinations last published to
        self._vids = {id(ep): vid for vid, ep in self.endpoints.items()}
        self.bad_datagrams = 0
        # what the link's faults kept from the aircraft: steps of a vehicle's telemetry an
        # outage held back, commands that arrived during its outage, commands in datagrams the
        # impairment lost on their way to it (the link's common ``link_stats``)
        self.telemetry_cut = self.commands_cut = self.commands_lost = 0
        self.tlog_skipped_datagrams = 0  # arrived with something not logged (junk, refused)
        self.tlog_skipped_bytes = 0
        self.impairment: Impairment | None = None  # what the link does to arriving datagrams
        # who may command the vehicles (without signing): the planner side and ground stations
        self.allowed_sysids: set[int] = set(allow_sysids)
        self._warned: dict[tuple[int, int], None] = {}  # (vehicle, stranger), bounded

    # ------------------------------------------------------------------ views
    def all_endpoints(self) -> list[Endpoint]:
        return [*self.endpoints.values(), *self.gcs]

    def address(self, vehicle: int) -> Address:
        return self.endpoints[vehicle].address

    def stats(self) -> dict[str, int]:
        out: dict[str, int] = {"bad_datagrams": self.bad_datagrams}
        for s in self.systems.values():
            for k, v in vars(s.stats).items():
                out[k] = out.get(k, 0) + v
        eps = self.all_endpoints()
        out["datagrams_sent"] = sum(e.tx_datagrams for e in eps)
        out["datagrams_received"] = sum(e.rx_datagrams for e in eps)
        out["peers_dropped"] = sum(e.peers_dropped for e in eps)
        out["addresses_dropped"] = sum(e.addresses_dropped for e in eps)
        if self.tlog is not None:
            out["tlog_skipped_datagrams"] = self.tlog_skipped_datagrams
            out["tlog_skipped_bytes"] = self.tlog_skipped_bytes
        if self.signing is not None:
            out.update(self.signing.stats.counts())
        return out

    # ------------------------------------------------------------------ out
    def _send(self, vid: int, msgs: list[Any], endpoints: Sequence[tuple[Endpoint, Address]]):
        """``msgs``: packed frames or pymavlink messages, sent as one datagram."""
        if not msgs or not endpoints:
            return
        try:  # (packed frames, the usual case)
            data = msgs[0] if len(msgs) == 1 and type(msgs[0]) is bytes else b"".join(msgs)
        except TypeError:
            mav = self.systems[vid].mav
            data = b"".join(m if isinstance(m, bytes) else m.pack(mav) for m in msgs)
        if self.signing is not None:
            data = self.signing.sign(data)
        for ep, to in endpoints:
            ep.send(data, to)
        if self.tlog is not None:
            self.tlog.write(self.world.time_s, data)

    def publish(self) -> None:
        """Send every vehicle's telemetry that is due at the world's time."""
        world = self.world
        t = world.time_s
        outages = world.outages
        ground = [(g, a) for g in self.gcs for a in g.destinations()]  # shared by all vehicles
        ground_key = tuple(a for _, a in ground)
        for tr in world.truth():
            vid = tr.vehicle
            if world.lost(vid):
                continue
            if outages and self._cut(vid, t):
                self.telemetry_cut += 1
                continue
            sysm = self.systems[vid]
            ep = self.endpoints[vid]
            addrs = ep.destinations()
            frames = sysm.due(t, tr)
            key = (*addrs, *ground_key)
            streamed = key == self._streamed.get(vid)
            if streamed and not frames:  # (most steps of a fast lockstep run)
                continue
            dests = [(ep, a) for a in addrs]
            if ground:
                dests += ground
            if not streamed:  # someone new may be among them
                self._streamed[vid] = key
                beat = any(f[7] == mavlink.MAVLINK_MSG_ID_HEARTBEAT for f in frames)
                greeted = self._announced.get(vid, set())
                self._announced[vid] = set(key)  # forget those no longer streamed to
                for e, a in dests:  # a new peer hears who is there and where home is at once
                    if a not in greeted:
                        hello = [sysm.message(mavlink.MAVLINK_MSG_ID_HOME_POSITION, tr)]
                        if not beat:
                            hello.insert(0, sysm.message(mavlink.MAVLINK_MSG_ID_HEARTBEAT, tr))
                        self._send(vid, hello, [(e, a)])
            if frames:
                self._send(vid, frames, dests)

    # ------------------------------------------------------------------ in
    def poll(
        self, endpoints: Sequence[Endpoint] | None = None, counts: Sequence[int] | None = None
    ) -> None:
        """Read and act on everything that has arrived (never blocks): on every endpoint, or
        on the vehicle endpoints given (and the ground-station endpoints); ``counts``: at most
        that many datagrams from each of ``endpoints`` (what lockstep knows it is owed)."""
        truth = {tr.vehicle: tr for tr in self.world.truth()}
        arrived = self._arrived if self.impairment is not None else self._datagram
        if endpoints is None:
            for vid, ep in self.endpoints.items():
                for data, addr in ep.receive():
                    arrived(data, addr, ep, truth, vid)
        else:
            vids = self._vids
            for k, ep in enumerate(endpoints):
                vid = vids.get(id(ep))
                if vid is None:  # not a vehicle's (a ground station's is read below)
                    continue
                for data, addr in ep.receive(None if counts is None else counts[k]):
                    arrived(data, addr, ep, truth, vid)
        for ep in self.gcs:
            for data, addr in ep.receive():
                self._arrived(data, addr, ep, truth, None)
        if self.impairment is not None:
            for data, addr, ep, only in self.impairment.due(self.world.time_s):
                self._datagram(data, addr, ep, truth, only)

    def _arrived(self, data: bytes, addr: Address, ep: Endpoint, truth: dict, only: int | None):
        imp = self.impairment
        if imp is None:
            self._datagram(data, addr, ep, truth, only)
            return
        lost = imp.lost
        imp.push((data, addr, ep, only), self.world.time_s)
        if imp.lost > lost:  # the commands it carried never reach the aircraft
            self.commands_lost += sum(_commanding(msg) for msg, _ in _messages(data)[0])

    def _datagram(self, data: bytes, addr: Address, ep: Endpoint, truth: dict, only: int | None):
        """One datagram: its messages acted on, and (``tlog``) only what was accepted logged:
        frames that parse and, with signing, are correctly signed and fresh; the rest is
        counted (``tlog_skipped_*``), so strangers cannot fill the disk."""
        logged: list[bytes] = []
        if self.signing is None:
            msgs, bad = _messages(data)
            if bad:
                self.bad_datagrams += 1
            for msg, raw in msgs:
                self._message(msg, addr, ep, truth, only, None)
                logged.append(raw)
        else:
            for frame, signed in self.signing.verified_frames(data):
                if signed[1] in self.systems and signed[2] == 1:  # our own frames sent back
                    self.signing.stats.replayed += 1
                    continue
                msgs, bad = _messages(frame)
                self.bad_datagrams += bool(bad)
                for msg, _ in msgs:
                    if self._message(msg, addr, ep, truth, only, signed):
                        logged.append(frame)
                        break
        if self.tlog is not None:
            kept = sum(map(len, logged))
            if kept < len(data):
                self.tlog_skipped_datagrams += 1
                self.tlog_skipped_bytes += len(data) - kept
            if logged:
                self.tlog.write(self.world.time_s, b"".join(logged))

    def _message(self, msg: Any, addr: Address, ep: Endpoint, truth: dict, only: int | None,
                 signed: tuple[int, int, int, int] | None) -> bool:  # fmt: skip
        """One message that arrived at ``ep`` (a vehicle's own endpoint: ``only`` is that
        vehicle). ``signed``: its verified signature (signing on), whose freshness is judged
        by the vehicle that would act on it, so that a frame replayed to another endpoint is
        still a replay. Returns whether it was accepted (signing: fresh somewhere)."""
        signing = self.signing
        target = getattr(msg, "target_system", None)
        if target is None:  # HEARTBEAT and other broadcasts
            fresh = signing is None or signed is None
            if not (fresh or signing.fresh(signed, ("endpoint", ep.address))):
                return False
            if msg.get_type() == "HEARTBEAT":  # a ground station announces itself
                # signed: the key, not the sysid, is the trust
                ep.add_peer(
                    addr, keep=signed is not None or msg.get_srcSystem() in self.allowed_sysids
                )
            return True
        accepted = signed is None
        if only is not None:
            targets = [only] if target in (0, only) else []
        else:
            targets = list(self.systems) if target == 0 else [target]
        comp = getattr(msg, "target_component", 0)
        for vid in targets:
            sysm = self.systems.get(vid)
            if sysm is None or self.world.lost(vid):
                continue
            if self._cut(vid, self.world.time_s):
                self.commands_cut += _commanding(msg)
                continue
            if comp not in (0, 1):
                sysm.stats.ignored += 1
                continue
            if signed is not None and signing is not None:
                if not signing.fresh(signed, vid):
                    continue
                accepted = True
            elif _commanding(msg) and msg.get_srcSystem() not in self.allowed_sysids:
                sysm.stats.rejected += 1
                self._warn_stranger(vid, msg.get_srcSystem(), ep, addr)
                continue
            replies = sysm.handle(msg, truth[vid])
            self._send(vid, replies, [(ep, addr)])
        if only is not None and not targets:
            self.systems[only].stats.ignored += 1
        return accepted

    def _warn_stranger(self, vid: int, src: int, ep: Endpoint, addr: Address) -> None:
        """A STATUSTEXT warning, once a vehicle and stranger, to the stranger and to every
        ground station."""
        if (vid, src) in self._warned:
            return
        self._warned[(vid, src)] = None
        if len(self._warned) > MAX_WARNED:  # the oldest may be warned again
            del self._warned[next(iter(self._warned))]
        sysm = self.systems[vid]
        text = f"ignoring commands from sysid {src} (not allowed)".encode()[:50]
        frame = sysm.mav.statustext_encode(mavlink.MAV_SEVERITY_WARNING, text).pack(sysm.mav)
        dests = [(ep, addr), *((g, a) for g in self.gcs for a in g.destinations())]
        self._send(vid, [frame], list(dict.fromkeys(dests)))

    def _cut(self, vehicle: int, t: float) -> bool:
        return self.world.link_cut(vehicle, t)

    def close(self) -> None:
        for ep in self.all_endpoints():
            ep.close()
