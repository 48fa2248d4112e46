"""The planner side of the MAVLink link, as a ground station or companion computer is.

- Discovers vehicles by HEARTBEAT (compid 1, any sysid the scenario has) on every endpoint it
  has, and remembers where each one is heard.
- Keeps the latest telemetry of each vehicle stamped with its own clock at receipt:
  GLOBAL_POSITION_INT (position, and the course ``atan2(v_east, v_north)`` of its velocity: not
  yaw, not VFR_HUD's whole degrees), VFR_HUD's airspeed, ATTITUDE's body rates (heading rate).
  The planners' view at a time is that telemetry carried forward over its age (dead reckoning
  at the reported velocity and heading rate).
- Declares a vehicle inactive when nothing at all has come from it for ``heartbeat_timeout_s``
  (its clock), and unavailable while its heartbeat says it is not in GUIDED (a ground station
  took it): the planners get ``active=False`` for it and take it back when it returns.
- Sends setpoints as ArduPlane's guided commands in COMMAND_INT (heading 43002 with p3 the
  lateral-acceleration limit ``v * turn_rate_max``, speed 43000, altitude 43001) when they change
  and at least every ``refresh_s``; checks each COMMAND_ACK and re-sends the latest value of a
  command not acknowledged within ``retry_s`` (idempotent: a newer value always replaces an
  older one before it is sent again).
- Sends its own HEARTBEAT (a GCS, sysid 255, compid 190) every second, which is how vehicles
  that listen (``udpin``) learn where to send."""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from operator import itemgetter

from planners.model import VehicleType
from planners.records import Setpoint, Telemetry
from sitl_bridge.envelope import clamp_speed
from sitl_bridge.frames import FlatEarth
from sitl_bridge.impair import Impairment
from sitl_bridge.mavlink import fast
from sitl_bridge.mavlink.codec import (
    MODE_GUIDED,
    PLANNER_COMPID,
    PLANNER_SYSID,
    Address,
    Endpoint,
    EndpointURL,
    mavlink,
    new_mav,
    open_endpoint,
)
from sitl_bridge.mavlink.signing import Signing

CMD_HEADING = 43002
CMD_SPEED = 43000
CMD_ALTITUDE = 43001
HEADING_DEADBAND_DEG = 0.01
SPEED_DEADBAND_MPS = 0.01
ALTITUDE_DEADBAND_M = 0.1
MAX_EXTRAPOLATION_S = 1.0

_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
_GPI = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
_VFR = mavlink.MAVLINK_MSG_ID_VFR_HUD
_ATT = mavlink.MAVLINK_MSG_ID_ATTITUDE
_ACK = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
_WANTED = {_HEARTBEAT, _GPI, _VFR, _ATT, _ACK}
_HB, _P, _V, _A, _K = (fast.field_index(m) for m in (_HEARTBEAT, _GPI, _VFR, _ATT, _ACK))


def _floats(msgid: int) -> Callable[[tuple], float] | None:
    """The sum of a message's float fields (finite only when every one is: float32 values
    cannot overflow a double's sum), or None when it has none."""
    at = fast.float_fields(msgid)
    if not at:
        return None
    if len(at) == 1:
        return itemgetter(at[0])
    get = itemgetter(*at)
    return lambda f: sum(get(f))


_FLOATS = {m: _floats(m) for m in _WANTED}
# field positions, read once
_A_PITCH = _A["pitch"]
_A_PITCHSPEED = _A["pitchspeed"]
_A_ROLL = _A["roll"]
_A_YAWSPEED = _A["yawspeed"]
_HB_CUSTOM_MODE = _HB["custom_mode"]
_K_COMMAND = _K["command"]
_K_RESULT = _K["result"]
_K_TARGET_SYSTEM = _K["target_system"]
_P_LAT = _P["lat"]
_P_LON = _P["lon"]
_P_RELATIVE_ALT = _P["relative_alt"]
_P_TIME_BOOT_MS = _P["time_boot_ms"]
_P_VX = _P["vx"]
_P_VY = _P["vy"]
_V_AIRSPEED = _V["airspeed"]
_PACK_COMMAND_INT = fast.packer(mavlink.MAVLINK_MSG_ID_COMMAND_INT)
_HEAD = struct.Struct("<BBBBBBHB").unpack_from  # a MAVLink 2 header after its 0xFD


@dataclass
class _Command:
    value: float
    sent_s: float  # when this value was last sent
    acked: bool = False


@dataclass
class _View:
    vehicle: int
    endpoint: Endpoint
    address: Address
    heard_s: float
    mode: int = -1
    gpi: tuple[float, float, float, float, float, float] | None = None  # t, x, y, alt, vn, ve
    airspeed_mps: float | None = None
    heading_rate_dps: float = 0.0
    commands: dict[int, _Command] = field(default_factory=dict)
    boot_s: float | None = None  # the latest GLOBAL_POSITION_INT's time_boot_ms, in s,
    boot_heard_s: float = 0.0  # and when (this side's clock) it arrived


@dataclass
class GroundStats:
    heartbeats: int = 0
    positions: int = 0
    commands_sent: int = 0
    retries: int = 0
    acks: int = 0
    acks_accepted: int = 0
    acks_rejected: int = 0
    bad_datagrams: int = 0
    declared_inactive: int = 0
    implausible: int = 0  # telemetry dropped: outside the area, invalid lat/lon, speeds
    other_endpoint: int = 0  # from a sysid already heard at another endpoint (dropped)


def _fast_limit(vt: VehicleType) -> float:
    """Faster than this, a vehicle of type ``vt`` is not believed (twice its top speed, and
    room for a strong tail wind)."""
    return 2.0 * vt.v_max_mps + 50.0


class GroundStation:
    """``endpoints``: where to reach vehicles (``udpout:HOST:PORT`` sends there, ``udpin`` listens
    there). ``vehicles``: the vehicle id and planning type of every vehicle of the scenario;
    others are not commanded."""

    def __init__(
        self,
        frame: FlatEarth,
        origin_alt_m: float,
        vehicles: Mapping[int, VehicleType],
        endpoints: Sequence[str | Address] = (),
        heartbeat_timeout_s: float = 3.0,
        retry_s: float = 0.5,
        refresh_s: float = 1.0,
        bind_host: str = "127.0.0.1",
        shared_clock: bool = False,
        signing: Signing | None = None,
        max_distance_m: float = math.inf,
    ) -> None:
        """``shared_clock``: the vehicles' ``time_boot_ms`` is this side's clock (one process,
        simulated time): telemetry is aged from its own stamp, so link delay is carried forward
        too; otherwise from its receipt. ``signing``: commands and heartbeats are signed, and
        only correctly signed, fresh telemetry is believed. ``max_distance_m``: positions farther
        from the origin are not believed (nor invalid lat/lon, nor speeds far outside the
        vehicle's type): dropped, counted, and one notice per vehicle (:attr:`notices`)."""
        self.shared_clock = shared_clock
        self.signing = signing
        self.frame = frame
        self.origin_alt_m = origin_alt_m
        self.types = dict(vehicles)
        self.timeout_s = heartbeat_timeout_s
        self.retry_s = retry_s
        self.refresh_s = refresh_s
        self.mav = new_mav(PLANNER_SYSID, PLANNER_COMPID)
        self.endpoints: list[Endpoint] = []
        self._shared: Endpoint | None = None
        try:
            for ep in endpoints:
                if isinstance(ep, tuple):  # a vehicle's address: our one sending socket
                    if self._shared is None:
                        self._shared = Endpoint((bind_host, 0))
                        self.endpoints.append(self._shared)
                    self._shared.peers[ep] = True
                    self._shared.max_peers = max(self._shared.max_peers, len(endpoints))
                else:
                    self.endpoints.append(open_endpoint(EndpointURL.parse(ep), bind_host))
        except BaseException:
            self.close()
            raise
        self.views: dict[int, _View] = {}
        self.stats = GroundStats()
        self.impairment: Impairment | None = None  # what the link does to arriving datagrams
        self._next_heartbeat = -math.inf
        self._was_active: dict[int, bool] = {}
        self.max_distance_m = max_distance_m
        self.notices: list[str] = []  # warnings for the user, once a vehicle and kind
        self._noticed: set[tuple[int, str]] = set()
        self.frames_heard = 0  # any frame at all (what is refused included)

    def _notice(self, vid: int, kind: str, text: str) -> None:
        if (vid, kind) not in self._noticed:
            self._noticed.add((vid, kind))
            self.notices.append(text)

    # ------------------------------------------------------------------ in
    def poll(
        self,
        now_s: float,
        endpoints: Sequence[Endpoint] | None = None,
        counts: Sequence[int] | None = None,
    ) -> None:
        """Read everything that has arrived (on ``endpoints``, default all); never blocks.
        ``counts``: at most that many datagrams from each of ``endpoints`` (lockstep's)."""
        for k, ep in enumerate(self.endpoints if endpoints is None else endpoints):
            for data, addr in ep.receive(None if counts is None else counts[k]):
                if ep is not self._shared:  # udpin: whoever sends here hears our heartbeat
                    ep.add_peer(addr, keep=ep.peers.get(addr, False))  # (vehicles' kept)
                if self.impairment is None:
                    self._datagram(data, ep, addr, now_s)
                else:
                    self.impairment.push((data, ep, addr), now_s)
        if self.impairment is not None:
            for data, ep, addr in self.impairment.due(now_s):
                self._datagram(data, ep, addr, now_s)

    def _datagram(self, data: bytes, ep: Endpoint, addr: Address, now_s: float) -> None:
        self.frames_heard += 1
        if self.signing is not None:
            frames = self.signing.accepted_frames(data)
            data = b"".join(frames)
            if not frames:
                return
        # the frames read in place (split_frames' framing, fast.decode's checks): what is not
        # wanted is not decoded; a corrupt wanted frame is counted
        types, message, defs, crc16, head = (
            self.types,
            self._message,
            fast.DEFS,
            fast.mcrf4xx,
            _HEAD,
        )
        i, n = 0, len(data)
        while i + 2 <= n:
            magic = data[i]
            if magic == 0xFE:  # MAVLink 1: nothing the planner side reads
                i += 8 + data[i + 1]
                if i > n:
                    break
                continue
            if magic != 0xFD or i + 10 > n:  # (a frame is at least 12 bytes)
                break
            plen, incompat, _, _, sysid, compid, lo, hi = head(data, i + 1)
            at, i = i, i + 12 + plen + (13 if incompat & 0x01 else 0)
            if i > n:
                break
            msgid = lo | (hi << 16)
            if msgid not in _WANTED:
                continue
            d = defs[msgid]
            end = at + 10 + plen
            body = d.body
            crc = data[end] | (data[end + 1] << 8)
            if (
                incompat & ~0x01
                or plen > body.size
                or crc16(data[at + 1 : end] + d.crc_extra) != crc
            ):
                self.stats.bad_datagrams += 1
                continue
            if plen < body.size:
                f = body.unpack(data[at + 10 : end] + bytes(body.size - plen))
            else:
                f = body.unpack_from(data, at + 10)
            if sysid in types and compid == 1:
                message(msgid, sysid, f, ep, addr, now_s)

    def _message(self, msgid: int, vid: int, f: tuple, ep: Endpoint, addr: Address, now: float):
        v = self.views.get(vid)
        if v is None:
            if msgid != _HEARTBEAT:
                return  # discovered by heartbeat
            v = self.views[vid] = _View(vid, ep, addr, now)
        if (v.endpoint is not ep or v.address != addr) and self.alive(vid, now):
            # one sysid at two places: the first is kept while it is heard (a vehicle that
            # went silent may come back from elsewhere)
            self.stats.other_endpoint += 1
            first = f"{v.address[0]}:{v.address[1]}"
            self._notice(vid, "endpoint", f"warning: vehicle {vid} is also heard from "
                         f"{addr[0]}:{addr[1]} (first from {first}): two systems with one "
                         "sysid? the first is kept")  # fmt: skip
            return
        floats = _FLOATS[msgid]
        if floats is not None and not math.isfinite(floats(f)):
            return  # nonsense (NaN, infinity) is not telemetry
        v.heard_s = now
        if msgid == _HEARTBEAT:  # where a vehicle is: where its heartbeat comes from
            v.endpoint, v.address = ep, addr
            if ep is not self._shared:
                ep.add_peer(addr, keep=True)  # strangers cannot push a vehicle out
            self.stats.heartbeats += 1
            v.mode = f[_HB_CUSTOM_MODE]
        elif msgid == _GPI:
            lat, lon = f[_P_LAT] * 1e-7, f[_P_LON] * 1e-7
            vn, ve = f[_P_VX] * 0.01, f[_P_VY] * 0.01
            x = y = 0.0
            why = None
            vt = self.types[vid]
            if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
                why = f"latitude {lat:.4f}, longitude {lon:.4f} are not a place"
            else:
                x, y = self.frame.to_xy(lat, lon)
                if math.hypot(x, y) > self.max_distance_m:
                    why = (f"{math.hypot(x, y) / 1000:.0f} km from the origin, far outside the "
                           f"scenario's area")  # fmt: skip
                elif math.hypot(vn, ve) > _fast_limit(vt):
                    why = (f"ground speed {math.hypot(vn, ve):.0f} m/s, far above its type's "
                           f"{vt.v_max_mps:g} m/s")  # fmt: skip
            if why is not None:
                self._implausible(vid, f"position ({why})")
                return
            self.stats.positions += 1
            v.boot_s, v.boot_heard_s = f[_P_TIME_BOOT_MS] * 1e-3, now
            stamp = v.boot_s if self.shared_clock else now
            v.gpi = (stamp, x, y, f[_P_RELATIVE_ALT] * 1e-3, vn, ve)
        elif msgid == _VFR:
            airspeed = float(f[_V_AIRSPEED])
            vt = self.types[vid]
            if not 0.5 * vt.v_min_mps <= airspeed <= _fast_limit(vt):
                self._implausible(vid, f"airspeed {airspeed:.1f} m/s, far outside its type's "
                                  f"{vt.v_min_mps:g}-{vt.v_max_mps:g} m/s")  # fmt: skip
                return
            v.airspeed_mps = airspeed
        elif msgid == _ATT:
            roll, pitch = f[_A_ROLL], f[_A_PITCH]
            q, r = f[_A_PITCHSPEED], f[_A_YAWSPEED]
            rate = (q * math.sin(roll) + r * math.cos(roll)) / max(math.cos(pitch), 1e-3)
            v.heading_rate_dps = math.degrees(rate)
        elif msgid == _ACK:
            if f[_K_TARGET_SYSTEM] not in (0, PLANNER_SYSID):
                return
            self.stats.acks += 1
            cmd = v.commands.get(f[_K_COMMAND])
            if f[_K_RESULT] == mavlink.MAV_RESULT_ACCEPTED:
                self.stats.acks_accepted += 1
            else:  # not retried; a new value is sent when it changes
                self.stats.acks_rejected += 1
            if cmd is not None:  # (an ACK does not say which value: a late one for an older
                cmd.acked = True  # value passes for the newest, which the refresh re-sends)

    def _implausible(self, vid: int, what: str) -> None:
        self.stats.implausible += 1
        self._notice(vid, "implausible", f"warning: vehicle {vid}: impossible telemetry "
                     f"dropped, e.g. {what}; such messages are counted, not believed")  # fmt: skip

    def counts(self) -> dict[str, int]:
        """This side's counters (and the signing ones, when signing is on)."""
        out = dict(vars(self.stats))
        if self.signing is not None:
            out.update(self.signing.stats.counts())
        return out

    # ------------------------------------------------------------------ the planners' view
    def alive(self, vehicle: int, now_s: float) -> bool:
        v = self.views.get(vehicle)
        return v is not None and now_s - v.heard_s <= self.timeout_s + 1e-9

    def telemetry(self, now_s: float) -> list[Telemetry]:
        out = []
        for vid, v in self.views.items():
            if v.gpi is None:
                continue
            t, x, y, alt, vn, ve = v.gpi
            age = min(max(now_s - t, 0.0), MAX_EXTRAPOLATION_S)
            course = math.degrees(math.atan2(ve, vn))
            course = (course + v.heading_rate_dps * age) % 360.0
            speed = v.airspeed_mps if v.airspeed_mps is not None else math.hypot(vn, ve)
            active = self.alive(vid, now_s) and v.mode == MODE_GUIDED
            if self._was_active.get(vid, True) and not active:
                self.stats.declared_inactive += 1
            self._was_active[vid] = active
            out.append(
                Telemetry(vid, now_s, x + ve * age, y + vn * age, alt, course, speed, active)
            )
        return out

    # ------------------------------------------------------------------ out
    def heartbeat(self, now_s: float) -> None:
        """Our GCS heartbeat, once a second (to every endpoint and every vehicle heard)."""
        if now_s < self._next_heartbeat:
            return
        self._next_heartbeat = now_s + 1.0
        data = self.mav.heartbeat_encode(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
        ).pack(self.mav)
        if self.signing is not None:
            data = self.signing.sign(data)
        sent: set[tuple[int, Address]] = set()
        for ep in self.endpoints:
            for to in ep.destinations():
                ep.send(data, to)
                sent.add((id(ep), to))
        for v in self.views.values():
            if (id(v.endpoint), v.address) not in sent:
                v.endpoint.send(data, v.address)
                sent.add((id(v.endpoint), v.address))

    def command(self, setpoints: Sequence[Setpoint], now_s: float) -> None:
        """Send what changed (or is due for a refresh or a retry) for each setpoint."""
        views, isfinite, limit = self.views, math.isfinite, self.timeout_s + 1e-9
        due, encode = self._due, self._encode
        for sp in setpoints:
            vid = sp.vehicle
            v = views.get(vid)
            if v is None or now_s - v.heard_s > limit or v.mode != MODE_GUIDED:
                continue  # (not alive, or not the planners')
            vt = self.types[vid]
            heading_deg, speed_mps, altitude_m = sp.heading_deg, sp.speed_mps, sp.altitude_m
            heading = heading_deg % 360.0
            if heading >= 359.995:
                heading = 0.0
            if not (isfinite(heading_deg) and isfinite(speed_mps) and isfinite(altitude_m)):
                continue  # never send nonsense
            speed = clamp_speed(speed_mps, vt)  # the one clamp of both links
            msgs = []
            if due(v, CMD_HEADING, heading, HEADING_DEADBAND_DEG, now_s):
                msgs.append(encode(vid, CMD_HEADING, heading, speed, vt))
            if due(v, CMD_SPEED, speed, SPEED_DEADBAND_MPS, now_s):
                msgs.append(encode(vid, CMD_SPEED, speed, speed, vt))
            if due(v, CMD_ALTITUDE, altitude_m, ALTITUDE_DEADBAND_M, now_s):
                msgs.append(encode(vid, CMD_ALTITUDE, altitude_m, speed, vt))
            if msgs:
                data = msgs[0] if len(msgs) == 1 else b"".join(msgs)
                if self.signing is not None:
                    data = self.signing.sign(data)
                v.endpoint.send(data, v.address)
                self.stats.commands_sent += len(msgs)

    def _due(self, v: _View, cmd: int, value: float, band: float, now: float) -> bool:
        last = v.commands.get(cmd)
        if last is None:
            v.commands[cmd] = _Command(value, now)
            return True
        if cmd == CMD_HEADING:
            delta = abs((value - last.value + 180.0) % 360.0 - 180.0)
        else:
            delta = abs(value - last.value)
        if delta > band:  # a new value (the record is this command's, kept in place)
            last.value, last.sent_s, last.acked = value, now, False
            return True
        if not last.acked and now - last.sent_s >= self.retry_s - 1e-9:
            self.stats.retries += 1
        elif now - last.sent_s < self.refresh_s - 1e-9:
            return False
        last.sent_s = now
        last.acked = False
        return True

    def _encode(self, vid: int, cmd: int, value: float, speed: float, vt: VehicleType) -> bytes:
        frame = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        p1 = p2 = p3 = 0.0
        z = 0.0
        if cmd == CMD_HEADING:  # course over ground, with the lateral-acceleration limit
            p1, p2, p3 = 0.0, value, speed * vt.turn_rate_max_rps
        elif cmd == CMD_SPEED:
            p1, p2 = 0.0, value
        else:
            z = value
        return _PACK_COMMAND_INT(
            self.mav, vid, 1, frame, cmd, 0, 0, p1, p2, p3,
            0.0, 0, 0, z,
        )  # fmt: skip

    def close(self) -> None:
        for ep in self.endpoints:
            ep.close()
