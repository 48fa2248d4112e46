"""One live fixed-wing over MAVLink, for ``sitl-bridge identify --connect``: the vehicle's
samples in, ArduPlane's guided commands out, every command checked by its COMMAND_ACK.

The only module of the identification that touches pymavlink (:mod:`sitl_bridge.identify.live`
flies the steps through it). Time is the vehicle's: ``time_boot_ms`` of GLOBAL_POSITION_INT,
so the steps last the same simulated time whatever speed-up the vehicle runs at. Silence is
judged by the wall clock (a silent vehicle has no time of its own)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from sitl_bridge.mavlink.codec import (
    MODE_GUIDED,
    PLANNER_COMPID,
    PLANNER_SYSID,
    Endpoint,
    EndpointURL,
    mavlink,
    new_mav,
    open_endpoint,
    parse_datagram,
    wait_readable,
)

CMD_HEADING = 43002
CMD_SPEED = 43000
CMD_ALTITUDE = 43001
COMMAND_NAMES = {CMD_HEADING: "GUIDED_CHANGE_HEADING (43002)",
                 CMD_SPEED: "GUIDED_CHANGE_SPEED (43000)",
                 CMD_ALTITUDE: "GUIDED_CHANGE_ALTITUDE (43001)"}  # fmt: skip
RESULT_NAMES = {
    mavlink.MAV_RESULT_ACCEPTED: "ACCEPTED",
    mavlink.MAV_RESULT_TEMPORARILY_REJECTED: "TEMPORARILY_REJECTED",
    mavlink.MAV_RESULT_DENIED: "DENIED",
    mavlink.MAV_RESULT_UNSUPPORTED: "UNSUPPORTED",
    mavlink.MAV_RESULT_FAILED: "FAILED",
}
# ArduPlane's custom_mode numbers (the ones a ground station is likely to switch to)
PLANE_MODES = {0: "MANUAL", 1: "CIRCLE", 2: "STABILIZE", 5: "FBWA", 6: "FBWB", 7: "CRUISE",
               10: "AUTO", 11: "RTL", 12: "LOITER", 13: "TAKEOFF", 15: "GUIDED",
               16: "INITIALISING"}  # fmt: skip


def mode_name(custom_mode: int) -> str:
    return PLANE_MODES.get(custom_mode, f"mode {custom_mode}")


class LiveError(RuntimeError):
    """Identification cannot go on; ``str()`` is one line for the user."""


class NoAnswerError(LiveError):
    """The vehicle is silent (no heartbeat, no telemetry, no COMMAND_ACK)."""


class RefusedError(LiveError):
    """The vehicle answered a command with something other than ACCEPTED."""


class LeftGuidedError(LiveError):
    """A ground station (or the autopilot) switched the vehicle out of GUIDED."""


@dataclass
class Samples:
    """What the vehicle reported, in its own time (s): course over ground (deg, from the
    velocity of GLOBAL_POSITION_INT), position (lat, lon deg), altitude above home (m), and
    airspeed (VFR_HUD, stamped with the latest position's time)."""

    t_s: list[float] = field(default_factory=list)
    course_deg: list[float] = field(default_factory=list)
    lat_deg: list[float] = field(default_factory=list)
    lon_deg: list[float] = field(default_factory=list)
    alt_m: list[float] = field(default_factory=list)
    speed_t_s: list[float] = field(default_factory=list)
    speed_mps: list[float] = field(default_factory=list)


class LiveVehicle:
    """``url``: ``udpout:HOST:PORT`` (the vehicle or a router listens there) or
    ``udpin:HOST:PORT`` (the vehicle sends there). We are a ground station, sysid 255."""

    def __init__(self, url: str, sysid: int, silence_s: float = 5.0) -> None:
        self.url = url
        self.sysid = sysid
        self.silence_s = silence_s
        self.endpoint: Endpoint = open_endpoint(EndpointURL.parse(url))
        self.mav = new_mav(PLANNER_SYSID, PLANNER_COMPID)
        self.samples = Samples()
        self.mav_type: int | None = None
        self.autopilot: int | None = None
        self.mode: int | None = None
        self.heard_wall = -math.inf
        self._peer = None  # where the vehicle is heard from (udpin)
        self._acks: dict[int, int] = {}
        self._params: dict[str, float] = {}
        self._next_heartbeat = -math.inf
        self.commands_sent = 0

    # ------------------------------------------------------------------ in
    def _send(self, msg) -> None:
        data = msg.pack(self.mav)
        to = self.endpoint.fixed_peer or self._peer
        if to is not None:
            self.endpoint.send(data, to)
        for peer in self.endpoint.destinations():
            if peer != to:
                self.endpoint.send(data, peer)

    def pump(self, timeout_s: float = 0.05) -> None:
        """Wait up to ``timeout_s`` for datagrams, read everything there is, keep our GCS
        heartbeat going (1 Hz wall)."""
        now = time.monotonic()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            self._send(self.mav.heartbeat_encode(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                mavlink.MAV_STATE_ACTIVE))  # fmt: skip
        wait_readable([self.endpoint], timeout_s)
        for data, addr in self.endpoint.receive():
            msgs, _ = parse_datagram(data)
            for m in msgs:
                if m.get_srcSystem() != self.sysid or m.get_srcComponent() != 1:
                    continue
                if self.endpoint.fixed_peer is None:
                    self._peer = addr
                    self.endpoint.add_peer(addr)
                self._message(m)

    def _message(self, m) -> None:
        kind = m.get_type()
        self.heard_wall = time.monotonic()
        s = self.samples
        if kind == "HEARTBEAT":
            self.mav_type, self.autopilot, self.mode = m.type, m.autopilot, m.custom_mode
        elif kind == "GLOBAL_POSITION_INT":
            t = m.time_boot_ms * 1e-3
            if s.t_s and t <= s.t_s[-1]:
                return  # a duplicate or a late one
            s.t_s.append(t)
            s.course_deg.append(math.degrees(math.atan2(m.vy, m.vx)) % 360.0)
            s.lat_deg.append(m.lat * 1e-7)
            s.lon_deg.append(m.lon * 1e-7)
            s.alt_m.append(m.relative_alt * 1e-3)
        elif kind == "VFR_HUD":
            if s.t_s:
                s.speed_t_s.append(s.t_s[-1])
                s.speed_mps.append(float(m.airspeed))
        elif kind == "COMMAND_ACK":
            if m.target_system in (0, PLANNER_SYSID):
                self._acks[m.command] = m.result
        elif kind == "PARAM_VALUE":
            name = m.param_id.decode() if isinstance(m.param_id, bytes) else m.param_id
            self._params[name.rstrip("\x00")] = float(m.param_value)

    # ------------------------------------------------------------------ checks
    def check_alive(self) -> None:
        if time.monotonic() - self.heard_wall > self.silence_s:
            raise NoAnswerError(
                f"vehicle {self.sysid} at {self.url} went silent (nothing for "
                f"{self.silence_s:g} s): identification stopped, nothing written"
            )

    def check_guided(self) -> None:
        if self.mode is not None and self.mode != MODE_GUIDED:
            raise LeftGuidedError(
                f"vehicle {self.sysid} left GUIDED for {mode_name(self.mode)}: identification "
                "stopped at once, no more commands sent, nothing written"
            )

    @property
    def time_s(self) -> float:
        """The vehicle's time (its latest position report); ``-inf`` before one."""
        return self.samples.t_s[-1] if self.samples.t_s else -math.inf

    # ------------------------------------------------------------------ connect
    def connect(self, timeout_s: float) -> None:
        """Wait for the vehicle's heartbeat and a position; :class:`LiveError` for no answer,
        for an aircraft that is not a fixed-wing, or one that is not in GUIDED."""
        deadline = time.monotonic() + timeout_s
        while self.mode is None or not self.samples.t_s:
            if time.monotonic() > deadline:
                what = "heartbeat" if self.mode is None else "position (GLOBAL_POSITION_INT)"
                raise NoAnswerError(
                    f"no {what} from sysid {self.sysid} at {self.url} within {timeout_s:g} s"
                )
            self.pump()
        if self.mav_type != mavlink.MAV_TYPE_FIXED_WING:
            raise LiveError(
                f"vehicle {self.sysid} is not a fixed-wing (HEARTBEAT type {self.mav_type}): "
                "identify flies model (1) of fixed-wing aircraft only"
            )
        if self.mode != MODE_GUIDED:
            raise LeftGuidedError(
                f"vehicle {self.sysid} is in {mode_name(self.mode)}, not GUIDED: take off, put "
                "it in GUIDED (e.g. MAVProxy: mode guided) and start again; nothing was sent"
            )

    def param(self, name: str, timeout_s: float = 2.0) -> float | None:
        """PARAM_REQUEST_READ by name, three tries; ``None`` if the vehicle has no such one."""
        for _ in range(3):
            self._send(self.mav.param_request_read_encode(self.sysid, 1, name.encode(), -1))
            deadline = time.monotonic() + timeout_s / 3.0
            while time.monotonic() < deadline:
                self.pump(0.02)
                if name in self._params:
                    return self._params[name]
        return None

    # ------------------------------------------------------------------ out
    def command(self, cmd: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0,
                z: float = 0.0, timeout_s: float = 3.0) -> None:  # fmt: skip
        """One COMMAND_INT, re-sent every 0.5 s until its COMMAND_ACK; :class:`RefusedError` for
        anything but ACCEPTED, :class:`NoAnswerError` for no ACK within ``timeout_s``."""
        self.check_guided()
        frame = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        msg = self.mav.command_int_encode(self.sysid, 1, frame, cmd, 0, 0, p1, p2, p3, 0.0, 0, 0, z)
        self._acks.pop(cmd, None)
        deadline = time.monotonic() + timeout_s
        while True:
            self._send(msg)
            self.commands_sent += 1
            resend = time.monotonic() + 0.5
            while time.monotonic() < min(resend, deadline):
                self.pump(0.01)
                result = self._acks.pop(cmd, None)
                if result is None:
                    continue
                if result == mavlink.MAV_RESULT_ACCEPTED:
                    return
                if result == mavlink.MAV_RESULT_FAILED:  # ArduPlane outside GUIDED: say so
                    until = time.monotonic() + 1.5
                    while time.monotonic() < until:
                        self.pump(0.05)
                        self.check_guided()
                value = {CMD_HEADING: f"heading {p2:g} deg, p3 {p3:g} m/s^2",
                         CMD_SPEED: f"airspeed {p2:g} m/s",
                         CMD_ALTITUDE: f"altitude {z:g} m"}[cmd]  # fmt: skip
                raise RefusedError(
                    f"vehicle {self.sysid} refused {COMMAND_NAMES[cmd]} ({value}): "
                    f"{RESULT_NAMES.get(result, result)}; identification stopped, nothing written"
                )
            if time.monotonic() >= deadline:
                raise NoAnswerError(
                    f"vehicle {self.sysid} at {self.url} did not acknowledge "
                    f"{COMMAND_NAMES[cmd]} within {timeout_s:g} s: identification stopped, "
                    "nothing written"
                )

    def close(self) -> None:
        self.endpoint.close()
