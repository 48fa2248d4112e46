"""Identify model (1) of a live fixed-wing over MAVLink (``sitl-bridge identify --connect URL
--sysid N``): the vehicle a person has put in GUIDED (ArduPlane SITL or a real one, our own
``sitl-bridge serve``) flies the same kinds of step responses the in-process identification
flies, by ArduPlane's guided commands, and :mod:`sitl_bridge.identify.fitting` (the same code)
fits them.

What it flies, all at one altitude held by GUIDED_CHANGE_ALTITUDE (43001), in this order:

1. continuous turns (the heading command kept 170 deg ahead, as in process) at each lateral-
   acceleration limit p3 of GUIDED_CHANGE_HEADING (43002; ArduPlane turns no harder than p3
   allows), at the middle of the speed range: the sustained turn rate each p3 gives;
2. heading steps of 10, 30, 90 and 179 deg both ways at the middle speed, with the p3 that
   reached the highest turn rate;
3. speed steps by GUIDED_CHANGE_SPEED (43000) across the speed range (AIRSPEED_MIN to
   AIRSPEED_MAX read from the vehicle by PARAM_REQUEST_READ, or given), one after another.

Safety: it commands only while the vehicle is in GUIDED (a switch away ends it at once and
nothing is written); before each step it brings the vehicle back towards where it started, so
it stays within ``radius_m``; a step that would leave the radius is cut short; Ctrl-C leaves
it flying towards its start point at the middle speed and held altitude, and says so; silence,
a refused command (DENIED, FAILED, ...) or an aircraft that is not a fixed-wing is one error.

The result is a vehicle-type file: the model (1) parameters a scenario's ``identified:`` type
reads, the fit's RMS, and every sample it was fitted to."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sitl_bridge.frames import FlatEarth
from sitl_bridge.identify.fitting import (
    HEADING_STEPS_DEG,
    Track,
    fit_heading,
    fit_speed,
    heading_rms,
    resample,
    speed_steps,
    track_rms,
    track_step,
    turn_speeds,
)
from sitl_bridge.mavlink.identify_client import (
    CMD_ALTITUDE,
    CMD_HEADING,
    CMD_SPEED,
    LiveError,
    LiveVehicle,
    NoAnswerError,
)

P3_MPS2 = (5.0, 10.0, 20.0, 40.0)  # lateral-acceleration limits of the turn sweep
TURN_S = 30.0  # each continuous turn (rate over its second half)
SPEED_STEP_S = 40.0  # each speed step, as in process
SETTLE_S = 5.0  # straight and level before a heading step
MAX_LEAD_DEG = 85.0  # turn_rate_max / alpha_theta kept below the planners' 90 deg


def heading_step_s(step_deg: float) -> float:
    """How long a heading step is recorded (as in process)."""
    return 25.0 + abs(step_deg) / 12.0


def longest_leg_m(v_max_mps: float) -> float:
    """The farthest one step can carry the vehicle (straight at top speed)."""
    return v_max_mps * max(SPEED_STEP_S, heading_step_s(179.0), TURN_S)


class StoppedError(LiveError):
    """Ctrl-C: the message says what the vehicle was left doing."""


@dataclass(frozen=True)
class LiveOptions:
    url: str
    sysid: int
    v_min_mps: float | None = None  # None: AIRSPEED_MIN of the vehicle
    v_max_mps: float | None = None
    altitude_m: float | None = None  # None: where it is (above home)
    radius_m: float | None = None  # None: 2 x the longest leg
    p3_mps2: tuple[float, ...] = P3_MPS2
    heading_steps_deg: tuple[float, ...] = HEADING_STEPS_DEG
    connect_timeout_s: float = 10.0
    silence_s: float = 5.0


class _Flight:
    def __init__(self, v: LiveVehicle, opts: LiveOptions, lo: float, hi: float, alt: float,
                 announce: Callable[[str], None]) -> None:  # fmt: skip
        self.v = v
        self.opts = opts
        self.lo, self.hi, self.alt = lo, hi, alt
        self.mid = turn_speeds(lo, hi)[1]
        s = v.samples
        self.frame = FlatEarth(s.lat_deg[-1], s.lon_deg[-1])
        self.radius_m = opts.radius_m if opts.radius_m is not None else 2.0 * longest_leg_m(hi)
        self.home_m = self.radius_m - longest_leg_m(hi)
        self.announce = announce
        self.max_dist_m = 0.0
        self.cut_short = 0
        self.t0_s = v.time_s

    # ------------------------------------------------------------------ where it is
    def xy(self) -> tuple[float, float]:
        s = self.v.samples
        return self.frame.to_xy(s.lat_deg[-1], s.lon_deg[-1])

    def dist(self) -> float:
        d = math.hypot(*self.xy())
        self.max_dist_m = max(self.max_dist_m, d)
        return d

    def bearing_home_deg(self) -> float:
        x, y = self.xy()
        return math.degrees(math.atan2(-x, -y)) % 360.0

    def course(self) -> float:
        return self.v.samples.course_deg[-1]

    # ------------------------------------------------------------------ flying
    def heading(self, deg: float, p3: float) -> None:
        deg = deg % 360.0
        if deg >= 359.995:
            deg = 0.0
        self.v.command(CMD_HEADING, 0.0, round(deg, 2), p3)

    def wait(self, duration_s: float, each: Callable[[], bool] | None = None) -> bool:
        """Let ``duration_s`` of the vehicle's time pass; ``each`` after every new sample may
        end it early (returns False then)."""
        v = self.v
        end = v.time_s + duration_s
        n = len(v.samples.t_s)
        last_new = time.monotonic()
        while v.time_s < end - 1e-9:
            v.pump(0.05)
            v.check_guided()
            v.check_alive()
            if len(v.samples.t_s) > n:
                n = len(v.samples.t_s)
                last_new = time.monotonic()
                if each is not None and not each():
                    return False
            elif time.monotonic() - last_new > self.opts.silence_s:
                raise NoAnswerError(
                    f"vehicle {v.sysid} sends no position (GLOBAL_POSITION_INT) for "
                    f"{self.opts.silence_s:g} s: identification stopped, nothing written"
                )
        return True

    def rate_dps(self, over_s: float = 1.0) -> float:
        """The course's rate of change over the last ``over_s`` of samples (deg/s)."""
        s = self.v.samples
        t = s.t_s
        i = len(t) - 1
        j = i
        while j > 0 and t[i] - t[j - 1] <= over_s + 1e-9:
            j -= 1
        if i == j:
            return math.inf
        d = (s.course_deg[i] - s.course_deg[j] + 180.0) % 360.0 - 180.0
        return d / (t[i] - t[j])

    def steady(self, p3: float) -> None:
        """Straight and level on the present course before a step: that course commanded,
        :data:`SETTLE_S`, then until the course holds within 0.5 deg/s (30 s at most), as the
        in-process steps start from trimmed straight flight."""
        self.heading(self.course(), p3)
        self.wait(SETTLE_S)
        self.wait(30.0, lambda: abs(self.rate_dps()) >= 0.5)

    def go_home(self, p3: float) -> None:
        """Back towards the start until within half the home radius, if it is beyond it."""
        if self.dist() <= self.home_m:
            return
        self.heading(self.bearing_home_deg(), p3)
        sent = [self.v.time_s]

        def steer() -> bool:
            if self.dist() <= 0.5 * self.home_m:
                return False
            if self.v.time_s - sent[0] >= 2.0:
                self.heading(self.bearing_home_deg(), p3)
                sent[0] = self.v.time_s
            return True

        limit = 2.0 * self.radius_m / self.lo + 120.0
        if self.wait(limit, steer):
            raise LiveError(
                f"vehicle {self.v.sysid} did not come back within {0.5 * self.home_m:.0f} m of "
                f"its start in {limit:.0f} s; identification stopped, nothing written"
            )

    def record(self, kind: str, heading_cmd: float, speed_cmd: float, duration_s: float,
               refresh: Callable[[], None] | None = None) -> Track | None:  # fmt: skip
        """The samples after the command was acknowledged, for ``duration_s`` (cut short at the
        radius), as a :class:`Track` from its first sample."""
        s = self.v.samples
        i0, j0 = len(s.t_s), len(s.speed_t_s)

        def watch() -> bool:
            if refresh is not None:
                refresh()
            return self.dist() <= self.radius_m

        if not self.wait(duration_s + 0.2, watch):
            self.cut_short += 1
            self.announce(f"  (step cut short at the {self.radius_m:.0f} m radius)")
        ts = s.t_s[i0:]
        st, sv = s.speed_t_s[j0:], s.speed_mps[j0:]
        if len(ts) < 20 or len(st) < 2:
            return None
        dur = min(duration_s, ts[-1] - ts[0], st[-1] - ts[0])
        t, hd = resample(ts, s.course_deg[i0:], ts[0], dur, angle=True)
        _, alt = resample(ts, s.alt_m[i0:], ts[0], dur)
        _, sp = resample(st, sv, ts[0], dur)
        return Track(kind, self.alt, heading_cmd, speed_cmd, t, hd, sp, alt)

    # ------------------------------------------------------------------ the three parts
    def turns(self) -> list[dict[str, float]]:
        out = []
        self.v.command(CMD_SPEED, 0.0, self.mid)
        for p3 in self.opts.p3_mps2:
            self.go_home(max(self.opts.p3_mps2))
            self.heading(self.course() + 170.0, p3)
            last = [self.v.time_s]
            t0 = self.v.time_s

            def keep_turning(p3: float = p3, last: list[float] = last) -> bool:
                if self.v.time_s - last[0] >= 0.5:
                    self.heading(self.course() + 170.0, p3)
                    last[0] = self.v.time_s
                return True

            self.wait(TURN_S, keep_turning)
            s = self.v.samples
            ts = np.asarray(s.t_s)
            keep = ts >= t0 + 0.5 * TURN_S
            psi = np.degrees(np.unwrap(np.radians(np.asarray(s.course_deg)[keep])))
            rate = float(np.polyfit(ts[keep], psi, 1)[0])
            out.append({"p3_mps2": p3, "rate_dps": round(rate, 3),
                        "p3_over_speed_dps": round(math.degrees(p3 / self.mid), 2)})  # fmt: skip
            self.announce(f"  turn with p3 {p3:g} m/s^2: {rate:.2f} deg/s")
            self.heading(self.course(), p3)  # level out
        return out

    def heading_steps(self, p3: float) -> list[Track]:
        tracks = []
        for s in self.opts.heading_steps_deg:
            for sign in (1.0, -1.0):
                step = sign * s if s < 180.0 else sign * 179.0
                self.go_home(p3)
                self.v.command(CMD_SPEED, 0.0, self.mid)
                self.steady(p3)
                cmd = (self.course() + step) % 360.0
                self.heading(cmd, p3)
                tr = self.record("heading", round(cmd, 2) % 360.0, self.mid, heading_step_s(step))
                if tr is not None:
                    tracks.append(tr)
                self.announce(f"  heading step {step:+g} deg")
        return tracks

    def speed_steps(self, p3: float) -> list[Track]:
        tracks = []
        steps = speed_steps(self.lo, self.hi)
        self.go_home(p3)
        self.heading(self.course(), p3)
        self.v.command(CMD_SPEED, 0.0, steps[0][0])
        self.wait(SPEED_STEP_S)
        for _, v1 in steps:
            if self.dist() > self.home_m:
                self.go_home(p3)
                self.steady(p3)
            course = self.course()
            self.heading(course, p3)
            self.v.command(CMD_SPEED, 0.0, v1)
            tr = self.record("speed", course, v1, SPEED_STEP_S)
            if tr is not None:
                tracks.append(tr)
            self.announce(f"  speed step to {v1:g} m/s")
        return tracks

    def leave_safe(self) -> str:
        """Towards the start at the middle speed and the held altitude (Ctrl-C)."""
        v = self.v
        hdg = self.bearing_home_deg() if self.dist() > 1.0 else self.course()
        p3 = max(self.opts.p3_mps2)
        v.command(CMD_HEADING, 0.0, round(hdg % 360.0, 2) % 360.0, p3, timeout_s=2.0)
        v.command(CMD_SPEED, 0.0, self.mid, timeout_s=2.0)
        v.command(CMD_ALTITUDE, z=self.alt, timeout_s=2.0)
        return (
            f"vehicle {v.sysid} left in GUIDED flying heading {hdg:.0f} deg (towards its start "
            f"point) at {self.mid:g} m/s, {self.alt:.0f} m above home"
        )


def _speed_range(v: LiveVehicle, opts: LiveOptions) -> tuple[float, float, str]:
    lo_p, hi_p = v.param("AIRSPEED_MIN"), v.param("AIRSPEED_MAX")
    lo = opts.v_min_mps if opts.v_min_mps is not None else lo_p
    hi = opts.v_max_mps if opts.v_max_mps is not None else hi_p
    if lo is None or hi is None:
        names = (("AIRSPEED_MIN", lo), ("AIRSPEED_MAX", hi))
        missing = " and ".join(n for n, x in names if x is None)
        raise LiveError(
            f"vehicle {v.sysid} has no parameter {missing}: give the speed range with "
            "--v-min-mps and --v-max-mps"
        )
    if not 0.0 < lo < hi:
        raise LiveError(f"speed range {lo:g}..{hi:g} m/s: must be 0 < min < max")
    source = "parameters AIRSPEED_MIN, AIRSPEED_MAX"
    if opts.v_min_mps is not None or opts.v_max_mps is not None:
        source = "command line" if lo_p is None or hi_p is None else "command line (within the "
        if lo_p is not None and hi_p is not None:
            if not lo_p - 1e-6 <= lo < hi <= hi_p + 1e-6:
                raise LiveError(
                    f"speed range {lo:g}..{hi:g} m/s is outside the vehicle's AIRSPEED_MIN.."
                    f"AIRSPEED_MAX {lo_p:g}..{hi_p:g} m/s (it would refuse those speeds)"
                )
            source += "parameters)"
    return float(lo), float(hi), source


def identify_live(opts: LiveOptions, announce: Callable[[str], None] = print) -> dict[str, Any]:
    """Fly and fit (see the module doc). Raises :class:`LiveError` (one line) when it cannot
    go on, :class:`StoppedError` on Ctrl-C after leaving the vehicle safe."""
    v = LiveVehicle(opts.url, opts.sysid, opts.silence_s)
    flight: _Flight | None = None
    try:
        v.connect(opts.connect_timeout_s)
        lo, hi, source = _speed_range(v, opts)
        alt = opts.altitude_m if opts.altitude_m is not None else v.samples.alt_m[-1]
        v.command(CMD_ALTITUDE, z=round(alt, 1))
        flight = _Flight(v, opts, lo, hi, alt, announce)
        if flight.home_m < 0.25 * flight.radius_m:
            raise LiveError(
                f"--radius-m {flight.radius_m:g}: too small for steps of up to "
                f"{longest_leg_m(hi):.0f} m at {hi:g} m/s; at least "
                f"{1.34 * longest_leg_m(hi):.0f} m"
            )
        announce(
            f"identifying vehicle {v.sysid} at {opts.url}: {lo:g}..{hi:g} m/s ({source}), "
            f"{alt:.0f} m above home, within {flight.radius_m:.0f} m of where it is now; "
            "Ctrl-C stops it safely"
        )
        announce("continuous turns:")
        turns = flight.turns()
        best = max(abs(r["rate_dps"]) for r in turns)
        p3 = next(r["p3_mps2"] for r in turns if abs(r["rate_dps"]) >= 0.98 * best)
        announce(f"heading steps (p3 {p3:g} m/s^2):")
        heading_tracks = flight.heading_steps(p3)
        announce("speed steps:")
        speed_tracks = flight.speed_steps(p3)
        announce("fitting...")
        return _fit(opts, v, flight, turns, p3, heading_tracks, speed_tracks, source)
    except KeyboardInterrupt:
        if flight is not None:
            try:
                where = flight.leave_safe()
            except LiveError as exc:
                where = f"could not leave it safe: {exc}"
        elif v.commands_sent:
            where = f"vehicle {v.sysid} left in GUIDED holding the altitude it was sent"
        else:
            where = "nothing was sent"
        raise StoppedError(f"interrupted: {where}; nothing written") from None
    finally:
        v.close()


def _fit(opts: LiveOptions, v: LiveVehicle, flight: _Flight, turns: list[dict[str, float]],
         p3: float, heading_tracks: Sequence[Track], speed_tracks: Sequence[Track],
         source: str) -> dict[str, Any]:  # fmt: skip
    if not heading_tracks or not speed_tracks:
        raise LiveError("too few samples to fit (is the vehicle streaming GLOBAL_POSITION_INT?)")
    sustained = next(abs(r["rate_dps"]) for r in turns if r["p3_mps2"] == p3)
    alpha_theta, rate_fit, rms_h = fit_heading(
        heading_tracks, (0.05, 3.0), (0.5 * sustained, 1.5 * sustained), rounds=5
    )
    alpha_v, rms_v = fit_speed(speed_tracks)
    rate_plan = min(sustained, MAX_LEAD_DEG * alpha_theta)
    reached = [float(x) for tr in speed_tracks for x in tr.speed_mps]
    return {
        "identified_over": "mavlink",
        "vehicle": {
            "sysid": v.sysid,
            "url": opts.url,
            "mav_type": v.mav_type,
            "autopilot": v.autopilot,
        },
        "alpha_theta": round(alpha_theta, 4),
        "alpha_v": round(alpha_v, 4),
        "v_min_mps": flight.lo,
        "v_max_mps": flight.hi,
        "turn_rate_max_dps": round(rate_plan, 2),
        "fit_turn_rate_dps": round(rate_fit, 2),
        "sustained_turn_rate_dps": round(sustained, 2),
        "turn_rate_capped": rate_plan < sustained,
        "fit_rms_heading_deg": round(rms_h, 3),
        "planning_rms_heading_deg": round(heading_rms(heading_tracks, alpha_theta, rate_plan), 3),
        "fit_rms_speed_mps": round(rms_v, 3),
        "speed_range_from": source,
        "speed_reached_mps": [round(min(reached), 2), round(max(reached), 2)],
        "altitude_m": round(flight.alt, 1),
        "heading_step_p3_mps2": p3,
        "turn_rate_vs_p3": turns,
        "radius_m": round(flight.radius_m, 1),
        "max_distance_from_start_m": round(flight.max_dist_m, 1),
        "steps_cut_short": flight.cut_short,
        "flight_time_s": round(v.time_s - flight.t0_s, 1),
        "commands_sent": v.commands_sent,
        "tracks": [
            {
                "kind": tr.kind,
                "step": round(track_step(tr), 2),
                "heading_cmd_deg": round(float(tr.heading_cmd_deg), 2),
                "speed_cmd_mps": round(float(tr.speed_cmd_mps), 2),
                "rms": round(track_rms(tr, alpha_theta, rate_fit, alpha_v), 3),
                "max_altitude_error_m": round(float(np.max(np.abs(tr.alt_m - flight.alt))), 2),
                "t_s": [round(float(x), 2) for x in tr.t],
                "heading_deg": [round(float(x), 3) for x in tr.heading_deg],
                "speed_mps": [round(float(x), 3) for x in tr.speed_mps],
                "alt_m": [round(float(x), 2) for x in tr.alt_m],
            }
            for tr in (*heading_tracks, *speed_tracks)
        ],
    }
