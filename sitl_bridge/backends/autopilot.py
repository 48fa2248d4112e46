"""Our autopilot for JSBSim's F-16: heading, airspeed and altitude hold, run in Python at the
simulation rate (120 Hz, once before every ``FGFDMExec.run()``).

Why Python and why ``fcs/fbw-override``. The F-16 file's fly-by-wire pitch channel feeds back
``6.2 * q`` (pitch rate, rad/s) against a stick command of at most 1, i.e. it is a pitch-rate
command limited to about 0.16 rad/s. In a level turn the body pitch rate is ``omega * sin(bank)``,
so through the stock FCS no level turn above about 9 deg/s is reachable at these speeds (this is
what the crude probe autopilot found). We therefore set ``fcs/fbw-override = 1`` (which the file
provides: elevator and aileron commands go straight to the surfaces) and close our own loops:

* roll: bank command -> roll-rate command -> aileron (proportional on roll-rate error plus a
  small integral on bank error);
* pitch: load-factor command -> elevator (PI on ``accelerations/Nz`` plus pitch-rate damping
  about the kinematic turn pitch rate), with a min-select angle-of-attack limiter;
* altitude: altitude error -> vertical-speed command -> vertical-acceleration command -> load
  factor ``(1 + a_z/g) / (cos(bank) cos(pitch))``;
* heading: ``omega_c = clip(k_psi * heading_error, +-turn_rate_max)``, bank
  ``atan(omega_c * V / g)``, limited by the load factor the airframe can sustain (lift limit at
  the angle-of-attack limit, and an adaptive thrust limit that gives the turn back when the
  engine is at full afterburner and speed decays);
* airspeed: a first-order reference ``v_ref' = a_v (v_c - v_ref)`` (acceleration-limited)
  tracked by throttle (PI, feedforward for acceleration and turn drag), speed brake when idle is
  not enough;
* yaw: the file's yaw damper stays on (it cannot be overridden); it feeds back ``100 r``, which
  in a steady turn would fight the turn, so the rudder command cancels the steady coordinated
  yaw rate ``g sin(bank) cos(pitch) / V``.

The choice of Python over a JSBSim system file was made by measurement (see the report in
``benchmarks/bench_sim.py``): the loop costs a few microseconds per frame against ~11-17 for the
F-16 step itself, and loading an extra system into the wheel's unmodified F-16 is not possible
through the Python API."""

from __future__ import annotations

import math
from dataclasses import dataclass

G = 9.80665
FT = 0.3048
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class AutopilotGains:
    """Tuning of :class:`F16Autopilot` (SI units, radians)."""

    # heading -> turn rate
    k_psi: float = 0.8  # 1/s, heading error to turn-rate command
    turn_rate_max_dps: float = 20.0  # commanded turn-rate limit
    bank_max_deg: float = 83.0  # geometric bank limit
    # roll
    k_phi: float = 3.0  # 1/s, bank error to roll-rate command
    roll_rate_max_dps: float = 120.0
    k_p: float = 0.25  # aileron per rad/s roll-rate error
    ki_phi: float = 0.1  # aileron per rad*s of bank error
    # pitch
    k_n: float = 0.5  # elevator per g of load-factor error
    ki_n: float = 0.3  # elevator per g*s
    k_q: float = 0.5  # elevator per rad/s of pitch-rate deviation
    alpha_max_deg: float = 25.0
    k_alpha: float = 0.3  # g per deg of alpha beyond the limit
    n_max: float = 7.0
    n_min: float = -1.0
    # altitude
    k_h: float = 0.25  # 1/s, altitude error to vertical-speed command
    hdot_max: float = 20.0  # m/s
    k_hd: float = 0.8  # 1/s, vertical-speed error to vertical acceleration
    ki_h: float = 0.02  # 1/s^2 integral of altitude error (m/s^2 per m*s)
    # speed
    alpha_v: float = 0.1  # 1/s, reference model
    accel_max: float = 6.0  # m/s^2
    decel_max: float = 3.0  # m/s^2
    k_v: float = 0.08  # throttle per m/s
    ki_v: float = 0.02  # throttle per m
    k_acc: float = 0.06  # throttle per m/s^2 of reference acceleration
    thr_n2: float = 0.04  # throttle per (n^2 - 1) feedforward for induced drag
    thr_trim: float = 0.2
    tau_r: float = 1.5  # s, yaw-damper washout
    # adaptive bank limit (thrust and lift limits)
    k_bank_h: float = 0.01  # rad/s of bank limit per m of altitude deficit at the alpha limit
    k_bank_v: float = 0.02  # rad/s of bank limit per m/s of speed deficit at full throttle
    dv_tol: float = 1.0  # m/s
    k_bank_up: float = 0.05  # rad/s, recovery of the bank limit while thrust is in hand


class F16Autopilot:
    """Heading / airspeed / altitude autopilot on one ``jsbsim.FGFDMExec`` (already loaded and
    initialised). Call :meth:`step` once before every ``fdm.run()``."""

    __slots__ = (
        "_bank_lim",
        "_bank_thrust",
        "_i_h",
        "_i_n",
        "_i_phi",
        "_i_v",
        "_in",
        "_n_mt",
        "_out",
        "_r_lp",
        "active",
        "alt_c",
        "bank_override",
        "dt",
        "gains",
        "heading_c",
        "max_turn",
        "n_override",
        "speed_c",
        "v_ref",
    )

    _READ = (
        "velocities/vt-fps",
        "flight-path/psi-gt-rad",
        "attitude/phi-rad",
        "attitude/theta-rad",
        "position/h-sl-ft",
        "velocities/h-dot-fps",
        "accelerations/Nz",
        "aero/alpha-rad",
        "velocities/p-rad_sec",
        "velocities/q-rad_sec",
        "velocities/r-rad_sec",
        "accelerations/n-pilot-x-norm",
        "accelerations/Ny",
    )
    _WRITE = (
        "fcs/aileron-cmd-norm",
        "fcs/elevator-cmd-norm",
        "fcs/rudder-cmd-norm",
        "fcs/throttle-cmd-norm",
        "fcs/speedbrake-cmd-norm",
    )

    def __init__(self, fdm: object, gains: AutopilotGains | None = None, dt: float = 1 / 120):
        self.gains = gains or AutopilotGains()
        self.dt = dt
        pm = fdm.get_property_manager()  # type: ignore[attr-defined]
        self._in = tuple(pm.get_node(n, True) for n in self._READ)
        self._out = tuple(pm.get_node(n, True) for n in self._WRITE)
        self.active = True
        fdm["fcs/fbw-override"] = 1.0  # type: ignore[index]
        self.heading_c = 0.0
        self.speed_c = 0.0
        self.alt_c = 0.0
        self.v_ref = 0.0
        self.n_override: float | None = None
        self.bank_override: float | None = None  # rad; fixed bank (measurements only)
        self.max_turn = 0  # +1 / -1: maximum-performance level turn right / left (see step)
        self._n_mt = 1.0
        self._i_h = 0.0
        self._i_n = 0.0
        self._i_phi = 0.0
        self._i_v = 0.0
        self._r_lp = 0.0
        self._bank_lim = math.radians(self.gains.bank_max_deg)
        self._bank_thrust = self._bank_lim
        self.capture()

    def capture(self, elevator: float = 0.0, throttle: float | None = None) -> None:
        """Hold the current state (heading, speed, altitude) and initialise the integrators
        (``elevator``: trimmed elevator command, ``throttle``: trimmed throttle command)."""
        vals = [n.get_double_value() for n in self._in]
        self.heading_c = vals[1]
        self.speed_c = vals[0] * FT
        self.v_ref = self.speed_c
        self.alt_c = vals[4] * FT
        self._i_h = 0.0
        self._i_n = elevator
        self._i_phi = 0.0
        self._i_v = (
            throttle if throttle is not None else self.gains.thr_trim
        ) - self.gains.thr_trim

    def set_setpoint(self, heading_rad: float, speed_mps: float, altitude_m: float) -> None:
        """Compass heading (rad, clockwise from north), true airspeed and altitude above sea
        level to hold."""
        self.heading_c = heading_rad
        self.speed_c = speed_mps
        self.alt_c = altitude_m

    def disengage(self) -> None:
        """Controls neutral, engine to idle and cut off by the caller; no more commands."""
        self.active = False
        out = self._out
        out[0].set_double_value(0.0)
        out[1].set_double_value(self._i_n)
        out[2].set_double_value(0.0)
        out[3].set_double_value(0.0)
        out[4].set_double_value(0.0)

    def step(self) -> None:
        if not self.active:
            return
        g = self.gains
        dt = self.dt
        i = self._in
        v = i[0].get_double_value() * FT
        psi = i[1].get_double_value()
        phi = i[2].get_double_value()
        theta = i[3].get_double_value()
        h = i[4].get_double_value() * FT
        hdot = i[5].get_double_value() * FT
        nz = i[6].get_double_value()
        alpha = i[7].get_double_value()
        p = i[8].get_double_value()
        q = i[9].get_double_value()
        r = i[10].get_double_value()
        nx = i[11].get_double_value()
        ny = i[12].get_double_value()
        if v < 30.0:
            v = 30.0
        cphi = math.cos(phi)
        sphi = math.sin(phi)
        cth = math.cos(theta)

        # ---- airspeed: reference model, throttle PI + feedforward, speed brake
        vdot_ref = g.alpha_v * (self.speed_c - self.v_ref)
        if vdot_ref > g.accel_max:
            vdot_ref = g.accel_max
        elif vdot_ref < -g.decel_max:
            vdot_ref = -g.decel_max
        self.v_ref += vdot_ref * dt
        ev = self.v_ref - v
        n_est = nz if nz > 1.0 else 1.0
        thr_ff = g.thr_trim + g.k_acc * vdot_ref + g.thr_n2 * (n_est * n_est - 1.0)
        thr = thr_ff + g.k_v * ev + self._i_v
        sat_hi = thr >= 1.0
        if thr > 1.0:
            thr = 1.0
        elif thr < 0.0:
            thr = 0.0
        if not ((sat_hi and ev > 0.0) or (thr <= 0.0 and ev < 0.0)):
            self._i_v += g.ki_v * ev * dt
        brake = 1.0 if (thr <= 0.0 and ev < -1.0) else 0.0

        # ---- bank limit, adaptive: give bank back when the turn is not sustainable, i.e. at full
        # throttle with airspeed decaying (thrust limit) or at the alpha limit below the target
        # altitude (lift limit); take it again while thrust and alpha are in hand.
        bmax = math.radians(g.bank_max_deg)
        alpha_lim = math.radians(g.alpha_max_deg)
        eh = self.alt_c - h
        deficit = 0.0
        if sat_hi and ev > g.dv_tol:
            deficit = g.k_bank_v * (ev - g.dv_tol)
        if alpha > alpha_lim - 0.02 and eh > 3.0:
            deficit += g.k_bank_h * (eh - 3.0)
        if deficit > 0.0:
            self._bank_thrust -= deficit * dt
        elif thr < 0.97 and alpha < alpha_lim - 0.03:
            self._bank_thrust += g.k_bank_up * dt
        if self._bank_thrust > bmax:
            self._bank_thrust = bmax
        elif self._bank_thrust < 0.35:
            self._bank_thrust = 0.35
        blim = self._bank_thrust
        self._bank_lim = blim

        # ---- heading -> turn rate -> bank
        e_psi = (self.heading_c - psi + math.pi) % _TWO_PI - math.pi
        wmax = math.radians(g.turn_rate_max_dps)
        omega_c = g.k_psi * e_psi
        if omega_c > wmax:
            omega_c = wmax
        elif omega_c < -wmax:
            omega_c = -wmax
        # vertical specific force not carried by Nz (thrust + lift along body x when pitched up,
        # side force): the turn rate at bank phi is g (1 - c_v) tan(phi) / (V cos(theta))
        c_v = math.sin(theta) * nx - sphi * cth * ny
        f_v = 1.0 - c_v
        if f_v < 0.5:
            f_v = 0.5
        elif f_v > 1.2:
            f_v = 1.2
        phi_c = math.atan(omega_c * v * cth / (G * f_v))
        if self.bank_override is not None:
            phi_c = self.bank_override
        elif phi_c > blim:
            phi_c = blim
        elif phi_c < -blim:
            phi_c = -blim

        # ---- roll
        e_phi = phi_c - phi
        pmax = math.radians(g.roll_rate_max_dps)
        p_c = g.k_phi * e_phi
        if p_c > pmax:
            p_c = pmax
        elif p_c < -pmax:
            p_c = -pmax
        self._i_phi += g.ki_phi * e_phi * dt
        if self._i_phi > 0.2:
            self._i_phi = 0.2
        elif self._i_phi < -0.2:
            self._i_phi = -0.2
        ail = g.k_p * (p_c - p) + self._i_phi
        if ail > 1.0:
            ail = 1.0
        elif ail < -1.0:
            ail = -1.0

        # ---- altitude -> load factor
        hdot_c = g.k_h * eh
        if hdot_c > g.hdot_max:
            hdot_c = g.hdot_max
        elif hdot_c < -g.hdot_max:
            hdot_c = -g.hdot_max
        self._i_h += g.ki_h * eh * dt
        if self._i_h > 3.0:
            self._i_h = 3.0
        elif self._i_h < -3.0:
            self._i_h = -3.0
        az_c = g.k_hd * (hdot_c - hdot) + self._i_h
        cc = cphi * cth
        if cc < 0.15:
            cc = 0.15
        n_c = (1.0 + az_c / G - c_v) / cc
        if n_c > g.n_max:
            n_c = g.n_max
        elif n_c < g.n_min:
            n_c = g.n_min

        if self.n_override is not None:
            n_c = self.n_override

        # ---- pitch: load factor PI, q damping, alpha limiter (min select)
        e_n = n_c - nz
        e_a = g.k_alpha * (math.radians(g.alpha_max_deg) - alpha) * (180.0 / math.pi)
        if e_a < e_n:
            e_n = e_a
        q_kin = G * (nz - cth * cphi) / v
        self._i_n -= g.ki_n * e_n * dt
        if self._i_n > 0.44:
            self._i_n = 0.44
        elif self._i_n < -1.0:
            self._i_n = -1.0
        elev = self._i_n - g.k_n * e_n + g.k_q * (q - q_kin)
        if elev > 0.44:
            elev = 0.44
        elif elev < -1.0:
            elev = -1.0

        # ---- yaw. The file's yaw damper (which cannot be overridden) drives the rudder with
        # about 0.1055 * (rudder_cmd + 100 r + 0.25 n_y); its 100 r term would fight any steady
        # turn. We cancel its low-pass part, so that it damps only r - r_lp (a washout damper).
        self._r_lp += (r - self._r_lp) * (dt / g.tau_r)
        rud = -9.54 * self._r_lp

        out = self._out
        out[0].set_double_value(ail)
        out[1].set_double_value(elev)
        out[2].set_double_value(rud)
        out[3].set_double_value(thr)
        out[4].set_double_value(brake)

    def _max_turn_step(
        self,
        v: float,
        phi: float,
        theta: float,
        h: float,
        hdot: float,
        nz: float,
        alpha: float,
        p: float,
        q: float,
        cphi: float,
        sphi: float,
        cth: float,
    ) -> None:
        """Maximum-performance sustained level turn (for measuring the airframe, not for
        flying setpoints): full afterburner; load factor from airspeed (pull harder when too
        fast, up to the angle-of-attack limit); bank from altitude (the bank whose vertical
        lift holds altitude at the current load factor); throttle comes back only if the turn is
        lift-limited (alpha at its limit and still too fast)."""
        g = self.gains
        dt = self.dt
        ev = v - self.speed_c  # positive: too fast -> pull more
        self._n_mt += 0.5 * ev * dt
        if self._n_mt > g.n_max:
            self._n_mt = g.n_max
        elif self._n_mt < 1.2:
            self._n_mt = 1.2
        n_c = self._n_mt + 0.2 * ev
        # throttle: full unless alpha-limited and too fast
        alpha_lim = math.radians(g.alpha_max_deg)
        if alpha > alpha_lim - math.radians(0.5) and ev > 0.5:
            self._i_v -= 0.05 * ev * dt
        else:
            self._i_v += 0.2 * dt
        if self._i_v > 1.0:
            self._i_v = 1.0
        elif self._i_v < 0.0:
            self._i_v = 0.0
        thr = self._i_v
        # altitude -> vertical acceleration -> bank
        eh = self.alt_c - h
        hdot_c = max(-g.hdot_max, min(g.hdot_max, g.k_h * eh))
        self._i_h += g.ki_h * eh * dt
        self._i_h = max(-3.0, min(3.0, self._i_h))
        az_c = g.k_hd * (hdot_c - hdot) + self._i_h
        nn = nz if nz > 1.05 else 1.05
        c = (1.0 + az_c / G) / (nn * cth)
        c = max(0.1, min(1.0, c))
        phi_c = self.max_turn * math.acos(c)
        e_phi = phi_c - phi
        pmax = math.radians(g.roll_rate_max_dps)
        p_c = max(-pmax, min(pmax, g.k_phi * e_phi))
        self._i_phi = max(-0.2, min(0.2, self._i_phi + g.ki_phi * e_phi * dt))
        ail = max(-1.0, min(1.0, g.k_p * (p_c - p) + self._i_phi))
        e_n = n_c - nz
        e_a = g.k_alpha * math.degrees(alpha_lim - alpha)
        if e_a < e_n:
            e_n = e_a
        q_kin = G * (nz - cth * cphi) / v
        self._i_n = max(-1.0, min(0.44, self._i_n - g.ki_n * e_n * dt))
        elev = max(-1.0, min(0.44, self._i_n - g.k_n * e_n + g.k_q * (q - q_kin)))
        out = self._out
        out[0].set_double_value(ail)
        out[1].set_double_value(elev)
        out[2].set_double_value(-9.54 * G * sphi * cth / v)
        out[3].set_double_value(thr)
        out[4].set_double_value(0.0)
