"""One aircraft's MAVLink behaviour (no sockets): messages in, replies and telemetry frames
out, as ArduPlane SITL answers them. :class:`VehicleSystem` is driven by the server
(:mod:`sitl_bridge.mavlink.vehicle`: transport, routing, trust, signing, impairment, tlog).

The vehicle side of the MAVLink link: every aircraft of the world is its own MAVLink system,
as ArduPlane SITL instances are.

Mapping (the project's MAVLink contract, docs/mavlink.md):

- sysid = vehicle id, compid 1 (autopilot), MAVLink 2 (MAVLink 1 frames are accepted).
- HEARTBEAT 1 Hz: FIXED_WING, ARDUPILOTMEGA, base_mode custom-mode-enabled + armed + guided,
  custom_mode the ArduPlane mode (GUIDED 15 at the start), system_status ACTIVE. A lost vehicle
  sends nothing and ignores everything.
- GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD 10 Hz; SYS_STATUS, GPS_RAW_INT 2 Hz (simulated time);
  HOME_POSITION (the scenario origin) to every new peer and on request.
- PARAM_REQUEST_LIST / PARAM_REQUEST_READ: a few read-only parameters (speeds, turn limit, loiter
  radius); PARAM_SET answers the unchanged value. MISSION_REQUEST_LIST: MISSION_COUNT 0.
- COMMAND_INT and COMMAND_LONG, answered by COMMAND_ACK: GUIDED_CHANGE_HEADING 43002 (p1 0
  course or 1 heading, p2 degrees 0-359.99, p3 lateral-acceleration limit >= 0), _SPEED 43000
  (p1 0 airspeed or 1 ground speed, p2 within the airframe's speed range), _ALTITUDE 43001 (z or
  p7 the altitude above the origin, in the aircraft's band), DO_CHANGE_SPEED 178 (p1 0/1, p2
  m/s, -1 no change): ACCEPTED; DENIED with nothing changed for out-of-range or non-finite
  values; the 4300x commands FAILED outside GUIDED. DO_SET_MODE 176 and SET_MODE: GUIDED,
  LOITER (circle where it is), RTL (fly back over the origin and circle). REQUEST_MESSAGE 512,
  SET_MESSAGE_INTERVAL 511, REQUEST_AUTOPILOT_CAPABILITIES 520, COMPONENT_ARM_DISARM 400 (arm
  accepted, disarm in flight denied), NAV_LOITER_UNLIM 17, NAV_RETURN_TO_LAUNCH 20; any other
  command UNSUPPORTED. Commands for another sysid are ignored.
- Go-to, as ArduPlane: DO_REPOSITION 192 (COMMAND_INT x/y/z in a global frame, or COMMAND_LONG
  p5/p6 degrees and p7 metres above home; p2 bit 1 switches to GUIDED, p3 > 0 the loiter radius)
  and SET_POSITION_TARGET_GLOBAL_INT (in GUIDED; no answer): the vehicle flies to the point and
  circles it clockwise, a ground station's until a guided heading or speed or a mode arrives.
  DO_REPOSITION outside GUIDED without the flag FAILED; a bad point DENIED.
- SYS_STATUS reports only the sensors the vehicle has (no geofence present or enabled; its
  health bit set, as ArduPilot sets it without a fence); FILE_TRANSFER_PROTOCOL is
  answered with a NAK (no files here: ListDirectory/OpenFileRO ... FailErrno ENOENT, a
  TerminateSession/ResetSessions ACK), as ArduPilot answers what it lacks, so a ground station
  falls back to PARAM_REQUEST_LIST and MISSION_REQUEST_LIST at once."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from planners import guidance
from planners.records import Setpoint
from sitl_bridge.frames import FlatEarth
from sitl_bridge.mavlink import fast
from sitl_bridge.mavlink.codec import (
    MODE_GUIDED,
    MODE_LOITER,
    MODE_NAMES,
    MODE_RTL,
    finite,
    mavlink,
    new_mav,
)
from sitl_bridge.world.base import VehicleTruth
from sitl_bridge.world.world import World

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FAILED = mavlink.MAV_RESULT_FAILED

CMD_HEADING = 43002
CMD_SPEED = 43000
CMD_ALTITUDE = 43001
CMD_DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED  # 178
CMD_DO_REPOSITION = mavlink.MAV_CMD_DO_REPOSITION  # 192
REPOSITION_CHANGE_MODE = mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE  # p2 bit
MAX_GOTO_M = 500_000.0  # a go-to point farther from the origin than this is DENIED
# SET_POSITION_TARGET_GLOBAL_INT.type_mask bits: x/y (lat/lon) and z ignored
_IGNORE_XY = 0b011
_IGNORE_Z = 0b100

# MAVLink FTP (FILE_TRANSFER_PROTOCOL payload): opcodes and the NAK errors ArduPilot sends
FTP_TERMINATE_SESSION = 1
FTP_RESET_SESSIONS = 2
FTP_ACK = 128
FTP_NAK = 129
FTP_ERR_FAIL_ERRNO = 2
FTP_ERR_UNKNOWN_COMMAND = 7
FTP_ENOENT = 2
FTP_FILE_OPS = set(range(3, 16))  # list, open, read, create, write, remove, ..., CRC32

BASE_MODE = (
    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
)
# SYS_STATUS sensors: gyro, accel, mag, absolute pressure, GPS, AHRS
SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_AHRS
)  # fmt: skip
ALTITUDE_MARGIN_M = 2000.0  # altitude commands within the start altitude +- this (and > 100 m)

# message id -> default interval (s) of what each vehicle streams
STREAMS = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.1,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 0.1,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 0.5,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 0.5,
}
_HB = mavlink.MAVLINK_MSG_ID_HEARTBEAT
_GPI = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
_ATT = mavlink.MAVLINK_MSG_ID_ATTITUDE
_VFR = mavlink.MAVLINK_MSG_ID_VFR_HUD
_SYS = mavlink.MAVLINK_MSG_ID_SYS_STATUS
_GPS = mavlink.MAVLINK_MSG_ID_GPS_RAW_INT
_PACK = {
    m: fast.packer(m)
    for m in (_HB, _GPI, _ATT, _VFR, _SYS, _GPS, mavlink.MAVLINK_MSG_ID_COMMAND_ACK)
}
_PACK_GPI = _PACK[_GPI]
_I32_MIN, _I32_MAX = -(2**31), 2**31 - 1
ON_REQUEST = {mavlink.MAVLINK_MSG_ID_HOME_POSITION, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION}
# what changes a vehicle: only allowed systems may send it (requests to read are anyone's)


@dataclass
class VehicleStats:
    commands: int = 0
    accepted: int = 0
    denied: int = 0
    unsupported: int = 0
    failed: int = 0
    ignored: int = 0  # addressed to another system
    rejected: int = 0  # commands from a system that is not allowed to command
    bad_datagrams: int = 0


@dataclass
class VehicleSystem:
    """One aircraft's MAVLink behaviour: messages in, messages out (no sockets)."""

    vehicle: int
    world: World
    frame: FlatEarth
    origin_alt_m: float
    v_min_mps: float
    v_max_mps: float
    turn_rate_max_dps: float
    loiter_radius_m: float
    heading_deg: float
    speed_mps: float
    altitude_m: float
    mode: int = MODE_GUIDED
    intervals: dict[int, float] = field(default_factory=lambda: dict(STREAMS))
    next_due: dict[int, float] = field(default_factory=dict)
    stats: VehicleStats = field(default_factory=VehicleStats)

    def __post_init__(self) -> None:
        self.mav = new_mav(self.vehicle, 1)
        self._earliest = -math.inf  # the earliest time a stream is due (due() skips before)
        self.altitude_band_m = (
            max(100.0, self.altitude_m - ALTITUDE_MARGIN_M),
            self.altitude_m + ALTITUDE_MARGIN_M,
        )

    # ------------------------------------------------------------------ state
    def state(self) -> tuple[Any, ...]:
        """Everything a command can change (what the fuzz test checks stays put)."""
        return (self.mode, self.heading_deg, self.speed_mps, self.altitude_m,
                tuple(sorted(self.intervals.items())))  # fmt: skip

    def _setpoint(self) -> None:
        self.world.apply(
            [Setpoint(self.vehicle, self.heading_deg, self.speed_mps, self.altitude_m)]
        )

    # ------------------------------------------------------------------ telemetry
    def due(self, t: float, truth: VehicleTruth) -> list[bytes]:
        """The frames of the streams due at ``t`` (each stream's next time then moves on)."""
        if t + 1e-9 < self._earliest:  # nothing is due (most steps of a fast lockstep run)
            return []
        out = []
        common = None
        earliest = math.inf
        next_due = self.next_due
        now = t + 1e-9
        for msgid, interval in self.intervals.items():
            if interval <= 0:
                continue
            nxt = next_due.get(msgid, 0.0)
            if now >= nxt:
                later, half = nxt + interval, t + 0.5 * interval
                nxt = next_due[msgid] = half if half > later else later  # (max: the first)
                if common is None:
                    common = self._common(truth)
                out.append(self.message(msgid, truth, common))
            if nxt < earliest:
                earliest = nxt
        self._earliest = earliest
        return out

    def _common(self, tr: VehicleTruth) -> tuple[int, int, int, int]:
        # MAVLink's conventions beyond the scenario's area: latitude saturates at +-90,
        # longitude wraps into [-180, 180) (FlatEarth's), every integer field saturates
        lat, lon = self.frame.to_latlon(tr.x_m, tr.y_m)
        lat_e7, lon_e7 = round(lat * 1e7), round(lon * 1e7)
        alt_mm = round((self.origin_alt_m + tr.altitude_m) * 1000.0)
        return (
            round(tr.time_s * 1000.0) & 0xFFFFFFFF,
            -900_000_000 if lat_e7 < -900_000_000 else min(lat_e7, 900_000_000),
            -1_800_000_000 if lon_e7 < -1_800_000_000 else min(lon_e7, 1_799_999_999),
            _I32_MIN if alt_mm < _I32_MIN else min(alt_mm, _I32_MAX),
        )

    def message(self, msgid: int, tr: VehicleTruth, common: tuple | None = None) -> bytes:
        """One packed frame of ``msgid`` from this vehicle's state."""
        mav = self.mav
        ms, lat_e7, lon_e7, alt_amsl_mm = common or self._common(tr)
        if msgid == _HB:
            return _PACK[_HB](
                mav, mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                BASE_MODE, self.mode, mavlink.MAV_STATE_ACTIVE, 3,
            )  # fmt: skip
        if msgid == _GPI:
            yaw_cdeg = round(math.degrees(tr.yaw_rad) % 360.0 * 100.0) % 36000
            rel_mm = round(tr.altitude_m * 1000.0)
            vn, ve, vd = (round(tr.v_north_mps * 100.0), round(tr.v_east_mps * 100.0),
                          round(tr.v_down_mps * 100.0))  # fmt: skip
            return _PACK_GPI(
                mav, ms, lat_e7, lon_e7, alt_amsl_mm,
                _I32_MIN if rel_mm < _I32_MIN else min(rel_mm, _I32_MAX),
                -32768 if vn < -32768 else min(vn, 32767),
                -32768 if ve < -32768 else min(ve, 32767),
                -32768 if vd < -32768 else min(vd, 32767), yaw_cdeg,
            )  # fmt: skip
        if msgid == _ATT:
            return _PACK[_ATT](
                mav, ms, tr.roll_rad, tr.pitch_rad, _wrap(tr.yaw_rad), tr.roll_rate_rps,
                tr.pitch_rate_rps, tr.yaw_rate_rps,
            )  # fmt: skip
        if msgid == _VFR:
            ground = math.hypot(tr.v_north_mps, tr.v_east_mps)
            return _PACK[_VFR](
                mav, tr.airspeed_mps, ground, int(math.degrees(tr.yaw_rad) % 360.0),
                _clamp(round(100 * tr.throttle), 0, 100), tr.altitude_m + self.origin_alt_m,
                -tr.v_down_mps,
            )  # fmt: skip
        if msgid == _SYS:
            # what the vehicle has, all enabled and healthy; no geofence, whose health bit is
            # set as ArduPilot sets it (a fence that is not there has not failed)
            sensors = SENSORS
            healthy = sensors | mavlink.MAV_SYS_STATUS_GEOFENCE
            return _PACK[_SYS](
                mav, sensors, sensors, healthy, 100, 12_600, -1,
                _clamp(round(100 * tr.fuel_fraction), 0, 100), 0, 0, 0, 0, 0, 0, 0, 0, 0,
            )  # fmt: skip
        if msgid == _GPS:
            ground = math.hypot(tr.v_north_mps, tr.v_east_mps)
            cog = round(tr.course_deg % 360.0 * 100.0) % 36000
            return _PACK[_GPS](
                mav, round(tr.time_s * 1e6), mavlink.GPS_FIX_TYPE_3D_FIX, lat_e7, lon_e7,
                alt_amsl_mm, 80, 120, _clamp(round(ground * 100), 0, 65534), cog, 14, 0, 0, 0, 0,
                0, 0,
            )  # fmt: skip
        if msgid == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            lat0, lon0 = self.frame.lat0_deg, self.frame.lon0_deg
            return mav.home_position_encode(
                round(lat0 * 1e7), round(lon0 * 1e7),
                round(self.origin_alt_m * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                0.0, 0.0, 0.0, round(tr.time_s * 1e6),
            ).pack(mav)  # fmt: skip
        if msgid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (
                mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            )
            return mav.autopilot_version_encode(
                caps, 0x00_01_00_00, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.vehicle
            ).pack(mav)
        raise ValueError(f"no message {msgid}")

    # ------------------------------------------------------------------ parameters
    def params(self) -> list[tuple[str, float]]:
        return [
            ("SYSID_THISMAV", float(self.vehicle)),
            ("AIRSPEED_MIN", self.v_min_mps),
            ("AIRSPEED_MAX", self.v_max_mps),
            ("AIRSPEED_CRUISE", 0.5 * (self.v_min_mps + self.v_max_mps)),
            ("WP_LOITER_RAD", self.loiter_radius_m),
            ("SB_TURN_MAX_DPS", self.turn_rate_max_dps),
        ]

    def _param_value(self, index: int) -> Any:
        ps = self.params()
        name, value = ps[index]
        return self.mav.param_value_encode(
            name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32, len(ps), index
        )

    # ------------------------------------------------------------------ messages in
    def handle(self, msg: Any, truth: VehicleTruth) -> list[Any]:
        """One message addressed to this vehicle (or broadcast); returns the replies."""
        kind = msg.get_type()
        if kind == "COMMAND_INT":  # (the planners' guided commands: the usual case)
            p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                 msg.z)  # fmt: skip
            return self._command(msg.command, p, msg.frame, msg, truth)
        if kind == "COMMAND_LONG":
            p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                 msg.param7)  # fmt: skip
            return self._command(msg.command, p, None, msg, truth)
        if kind == "SET_MODE":
            result = self._set_mode(msg.custom_mode, truth)
            return [self._ack(mavlink.MAV_CMD_DO_SET_MODE, result, msg)]
        if kind == "PARAM_REQUEST_LIST":
            return [self._param_value(i) for i in range(len(self.params()))]
        if kind == "PARAM_REQUEST_READ":
            names = [n for n, _ in self.params()]
            pid = _name(msg.param_id)
            if 0 <= msg.param_index < len(names):
                return [self._param_value(msg.param_index)]
            if msg.param_index == -1 and pid in names:
                return [self._param_value(names.index(pid))]
            return []
        if kind == "PARAM_SET":  # read-only: the unchanged value is the answer
            names = [n for n, _ in self.params()]
            pid = _name(msg.param_id)
            return [self._param_value(names.index(pid))] if pid in names else []
        if kind == "SET_POSITION_TARGET_GLOBAL_INT":
            self._position_target(msg)
            return []
        if kind == "FILE_TRANSFER_PROTOCOL":
            return self._ftp(msg)
        if kind == "MISSION_REQUEST_LIST":
            return [
                self.mav.mission_count_encode(
                    msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type
                )
            ]
        return []

    def _ack(self, command: int, result: int, msg: Any) -> Any:
        st = self.stats
        if result == ACCEPTED:
            st.accepted += 1
        elif result == DENIED:
            st.denied += 1
        elif result == UNSUPPORTED:
            st.unsupported += 1
        elif result == FAILED:
            st.failed += 1
        return _PACK[mavlink.MAVLINK_MSG_ID_COMMAND_ACK](
            self.mav, command, result, 0, 0,
            msg.get_srcSystem(), msg.get_srcComponent(),
        )  # fmt: skip

    def _command(self, cmd: int, p: Sequence[float], frame: int | None, msg: Any,
                 tr: VehicleTruth) -> list[Any]:  # fmt: skip
        self.stats.commands += 1
        extra: list[Any] = []
        if cmd == CMD_HEADING:
            result = self._heading(p)
        elif cmd == CMD_SPEED:
            result = self._speed(p[0], p[1], allow_keep=False)
        elif cmd == CMD_DO_CHANGE_SPEED:
            result = self._speed(p[0], p[1], allow_keep=True, any_mode=True)
        elif cmd == CMD_ALTITUDE:
            result = self._altitude(p[6], frame)
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            result = self._set_mode(p[1], tr) if finite(p[0], p[1]) else DENIED
        elif cmd == CMD_DO_REPOSITION:
            result = self._reposition(p, frame, tr)
        elif cmd == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
            result = self._set_mode(MODE_LOITER, tr)
        elif cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = self._set_mode(MODE_RTL, tr)
        elif cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            msgid = int(p[0]) if finite(p[0]) and p[0] >= 0 and p[0] == int(p[0]) else -1
            if msgid in STREAMS or msgid in ON_REQUEST:
                result = ACCEPTED
                extra.append(self.message(msgid, tr))
            else:
                result = DENIED
        elif cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result = ACCEPTED
            extra.append(self.message(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, tr))
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._interval(p[0], p[1])
        elif cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            result = ACCEPTED if p[0] == 1.0 else DENIED  # flying: no disarm
        else:
            result = UNSUPPORTED
        return [self._ack(cmd, result, msg), *extra]

    def _heading(self, p: Sequence[float]) -> int:
        kind, heading, accel = p[0], p[1], p[2]
        if not finite(kind, heading, accel) or kind not in (0.0, 1.0):
            return DENIED
        if not 0.0 <= heading < 360.0 or accel < 0.0:
            return DENIED
        if self.mode != MODE_GUIDED:
            return FAILED
        self.heading_deg = heading
        self.world.give_back(self.vehicle)  # a go-to ends: the heading flies it
        self._setpoint()
        return ACCEPTED

    def _speed(self, kind: float, speed: float, allow_keep: bool, any_mode: bool = False) -> int:
        if not finite(kind, speed) or kind not in (0.0, 1.0):
            return DENIED
        if allow_keep and speed == -1.0:
            return ACCEPTED
        if not self.v_min_mps - 1e-6 <= speed <= self.v_max_mps + 1e-6:
            return DENIED
        if self.mode != MODE_GUIDED and not any_mode:
            return FAILED
        self.speed_mps = min(max(speed, self.v_min_mps), self.v_max_mps)
        if self.mode == MODE_GUIDED and self.world.taken(self.vehicle) == "GUIDED":
            self._hold_course(self.world.truth_of(self.vehicle))
        self._setpoint()
        return ACCEPTED

    def _above_home(self, z: float, frame: int | None) -> float | None:
        """A command's altitude as the vehicle flies it (above home), or None for a frame it
        does not take or an altitude outside its band (NaN included)."""
        if frame in (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT):
            z -= self.origin_alt_m
        elif frame not in (None, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                           mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):  # fmt: skip
            return None
        lo, hi = self.altitude_band_m
        return z if lo <= z <= hi else None

    def _altitude(self, z: float, frame: int | None) -> int:
        if not finite(z):
            return DENIED
        z = self._above_home(z, frame)
        if z is None:
            return DENIED
        if self.mode != MODE_GUIDED:
            return FAILED
        self.altitude_m = z
        self.world.set_altitude(self.vehicle, z)
        self._setpoint()
        return ACCEPTED

    def _hold_course(self, tr: VehicleTruth | None) -> None:
        """A go-to ends: hold the present course until a heading arrives."""
        self.world.give_back(self.vehicle)
        if tr is not None:
            self.heading_deg = tr.course_deg % 360.0

    # ------------------------------------------------------------------ go-to
    def _goto_point(self, lat_deg: float, lon_deg: float, alt_m: float | None,
                    frame: int | None) -> int:  # fmt: skip
        """Check a go-to point (alt None: keep the altitude); ACCEPTED when it is taken."""
        if not finite(lat_deg, lon_deg) or not (-90 <= lat_deg <= 90 and -180 <= lon_deg <= 180):
            return DENIED
        x, y = self.frame.to_xy(lat_deg, lon_deg)
        if math.hypot(x, y) > MAX_GOTO_M:
            return DENIED
        z = self.altitude_m if alt_m is None else self._above_home(alt_m, frame)
        if z is None:
            return DENIED
        self._goto_xy = (x, y, z)
        return ACCEPTED

    def _reposition(self, p: Sequence[float], frame: int | None, tr: VehicleTruth) -> int:
        """MAV_CMD_DO_REPOSITION, as ArduPlane: fly to the point in GUIDED and circle it."""
        if frame is None:  # COMMAND_LONG: degrees, metres above home
            lat, lon = p[4], p[5]
        else:
            lat, lon = p[4] * 1e-7, p[5] * 1e-7
        alt = p[6] if finite(p[6]) else None  # NaN: keep the altitude
        flags, radius = p[1], p[2]
        if not finite(flags, radius):
            return DENIED
        result = self._goto_point(lat, lon, alt, frame)
        if result != ACCEPTED:
            return result
        if not int(flags) & REPOSITION_CHANGE_MODE and self.mode != MODE_GUIDED:
            return FAILED
        r = radius if radius > 0 else self.loiter_radius_m
        self._go(r, tr)
        return ACCEPTED

    def _position_target(self, msg: Any) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT, as ArduPlane: in GUIDED, the position (and altitude)
        of the target; velocities, accelerations and yaw are not used. No answer."""
        if self.mode != MODE_GUIDED:
            return
        mask = msg.type_mask
        frame = msg.coordinate_frame
        if frame in (mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            frame = {mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
                     mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT:
                     mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT}[frame]  # fmt: skip
        alt = None if mask & _IGNORE_Z else float(msg.alt)
        if mask & _IGNORE_XY == _IGNORE_XY:  # altitude only
            if alt is not None and self._altitude(alt, frame) == ACCEPTED:
                self.stats.accepted += 1
            return
        if mask & _IGNORE_XY:  # one of lat/lon without the other: not a point
            self.stats.denied += 1
            return
        if self._goto_point(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt, frame) != ACCEPTED:
            self.stats.denied += 1
            return
        self.stats.accepted += 1
        self._go(self.loiter_radius_m, self.world.truth_of(self.vehicle))

    def _go(self, radius_m: float, tr: VehicleTruth | None) -> None:
        x, y, z = self._goto_xy
        self.mode = MODE_GUIDED
        self.altitude_m = z
        self.world.set_altitude(self.vehicle, z)
        self.world.take(self.vehicle, "GUIDED", guidance.Circle(x, y, radius_m, -1))

    # ------------------------------------------------------------------ FTP
    def _ftp(self, msg: Any) -> list[Any]:
        """MAVLink FTP: no files here, answered at once as ArduPilot answers what it lacks."""
        payload = bytes(msg.payload)
        if len(payload) < 12:
            return []
        seq = payload[0] | payload[1] << 8
        session, opcode = payload[2], payload[3]
        if opcode in (FTP_TERMINATE_SESSION, FTP_RESET_SESSIONS):
            reply, data = FTP_ACK, b""
        elif opcode in FTP_FILE_OPS:
            reply, data = FTP_NAK, bytes((FTP_ERR_FAIL_ERRNO, FTP_ENOENT))
        else:
            reply, data = FTP_NAK, bytes((FTP_ERR_UNKNOWN_COMMAND,))
        head = bytes(((seq + 1) & 0xFF, (seq + 1) >> 8 & 0xFF, session, reply, len(data), opcode,
                      0, 0, 0, 0, 0, 0))  # fmt: skip
        body = (head + data).ljust(251, b"\0")
        return [
            self.mav.file_transfer_protocol_encode(
                0, msg.get_srcSystem(), msg.get_srcComponent(), list(body)
            )
        ]

    def _interval(self, msgid_f: float, interval_us: float) -> int:
        if not finite(msgid_f, interval_us) or msgid_f != int(msgid_f):
            return DENIED
        msgid = int(msgid_f)
        if msgid not in STREAMS:
            return DENIED
        if interval_us == 0:
            self.intervals[msgid] = STREAMS[msgid]
        elif interval_us == -1:
            self.intervals[msgid] = 0.0
        elif 10_000 <= interval_us <= 10_000_000:
            self.intervals[msgid] = interval_us * 1e-6
        else:
            return DENIED
        self.next_due.pop(msgid, None)
        self._earliest = -math.inf  # due() looks again
        return ACCEPTED

    def _set_mode(self, custom_mode: float, tr: VehicleTruth) -> int:
        if not finite(custom_mode) or custom_mode not in MODE_NAMES:
            return DENIED
        mode = int(custom_mode)
        if mode == self.mode:
            if mode == MODE_GUIDED and self.world.taken(self.vehicle) == "GUIDED":
                self._hold_course(tr)  # GUIDED set again: a go-to ends, the planners' again
                self._setpoint()
            return ACCEPTED
        self.mode = mode
        if mode == MODE_GUIDED:  # hold the present course and speed until commanded
            self.world.give_back(self.vehicle)
            self.heading_deg = tr.course_deg % 360.0
            self.speed_mps = min(max(tr.airspeed_mps, self.v_min_mps), self.v_max_mps)
            self._setpoint()
        elif mode == MODE_LOITER:  # clockwise round where it is, as ArduPlane
            self.world.take(
                self.vehicle, "LOITER", guidance.Circle(tr.x_m, tr.y_m, self.loiter_radius_m, -1)
            )
        else:  # RTL: back over the origin (home), and circle there
            home = guidance.Circle(0.0, 0.0, self.loiter_radius_m, -1)
            self.world.take(self.vehicle, "RTL", home)
        return ACCEPTED


def _cm(v_mps: float) -> int:
    return max(-32768, min(32767, round(v_mps * 100.0)))


def _clamp(v: int, lo: int, hi: int) -> int:
    return lo if v < lo else hi if v > hi else v


def _i32(v: float) -> int:
    return _clamp(round(v), -(2**31), 2**31 - 1)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _name(param_id: Any) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", "replace")
    return str(param_id).rstrip("\x00")
