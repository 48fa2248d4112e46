"""Our autopilot for JSBSim's F-16: a model-following heading, airspeed and altitude hold, run in
Python at the simulation rate (120 Hz, once before every ``FGFDMExec.run()``).

Model following. The autopilot's job is to make the airframe answer heading and speed setpoints
*the way model (1) says*. So it integrates model (1) itself as a reference model at 120 Hz with
the airframe's planning parameters (:class:`ReferenceModel`)::

    psi_ref' = sat(alpha_theta * wrap(psi_c - psi_ref), +-turn_rate_max)
    v_ref'   = alpha_v * (clip(v_c, v_min, v_max) - v_ref)

and tracks the reference:

* heading: turn-rate command = the reference's own turn rate predicted ``t_lead_s`` ahead (a lead
  that cancels the roll-in lag of bank and load factor) + feedback on the heading error
  ``psi_ref - psi`` and on its rate ``psi_ref' - psi'``; bank ``atan(omega_c V / g)`` (corrected
  for the vertical force not carried by Nz). The reference's turn-rate limit is set below what
  the airframe can sustain (see :mod:`sitl_bridge.identify`), so the feedback has margin to
  catch up the unavoidable roll-in lag at the start of a turn with a brief, slightly tighter turn;
* airspeed: throttle = trim + feedforward of ``v_ref'`` and of turn drag + PI on ``v_ref - v``;
  no acceleration limits other than model (1)'s (the reference's alpha_v is chosen so that the
  largest deceleration model (1) asks for over the speed range is within what the airframe can
  do at idle);
* the reference is kept within ``resync_heading_deg`` / ``resync_speed_mps`` of the real aircraft
  (after a disturbance, or a setpoint beyond the airframe) so that it cannot wind up.

Inner loops. The F-16 file's fly-by-wire pitch channel feeds back ``6.2 * q`` (pitch rate, rad/s)
against a stick command of at most 1, i.e. it is a pitch-rate command limited to about 0.16
rad/s. In a level turn the body pitch rate is ``omega * sin(bank)``, so through the stock FCS no
level turn above about 9 deg/s is reachable at these speeds. We therefore set
``fcs/fbw-override = 1`` (which the file provides: elevator and aileron commands go straight to
the surfaces) and close our own loops:

* roll: bank command -> roll-rate command (linear near the command, a constant-deceleration law
  further out) -> aileron (feedforward of the roll-rate command, a small integral on bank
  error, and roll-rate feedback only while rolling away from wings level faster than commanded:
  it brakes the roll-in, where the pro-roll rudder's sideslip otherwise rolls the aircraft past
  the bank command, by up to 15 deg);
* pitch: load-factor command -> elevator (PI on ``accelerations/Nz`` plus pitch-rate damping
  about the kinematic turn pitch rate), with a min-select angle-of-attack limiter;
* altitude: altitude error -> vertical-speed command -> vertical-acceleration command -> load
  factor ``1 / cos(bank_pred) + (a_z/g) / max(cos(bank), cc_alt)`` (pitch and the vertical
  force not carried by Nz aside): the level-turn g at the bank predicted ``t_nlead`` ahead while
  rolling in (so the g builds with the bank, not before it, where it would only climb), and an
  altitude correction whose 1/cos(bank) gain is capped (otherwise a few metres high at 80 deg of
  bank take most of the turn's g away, and the heading falls behind);
* bank limit: geometric, and an adaptive thrust/lift limit that gives the turn back when the
  engine is at full afterburner and speed decays, or alpha is at its limit below the altitude;
* yaw: the file's yaw damper stays on (it cannot be overridden); it feeds back ``100 r``, which
  in a steady turn would fight the turn. While rolling to a new bank the rudder cancels it about
  the coordinated yaw rate and adds pro-roll rudder from the aileron (a fast roll-in); once the
  bank is held (bank error below ``blend_phi_deg``) it blends to a washout damper without the
  interconnect (``k_rcancel_ss`` of the damper's low-pass part), whose smaller sideslip leaves
  more lift and thrust for the turn: at the edge of the envelope this sustains 6-7 % more
  turn rate.

Turn-rate limit. The reference's limit is one number, or scheduled on airspeed and the altitude
the aircraft is at (:class:`ReferenceModel`): a schedule makes the aircraft turn at a fixed
fraction of its best sustained turn everywhere (``f16-agile``).

The F-16 file's aileron also moves the flaperons symmetrically (``fcs/flaperon-mix-rad`` sums
the left and right flaperon, in which the aileron has the same sign), so it changes lift: about
-1.2 g at aileron +0.6 (right roll) and +1.2 g at -0.6 (left roll) at 135 m/s. Rolling in, the
load-factor loop sees this as a disturbance; that is the left/right asymmetry of the steps. (Not
fighting it, i.e. taking it out of the Nz error, measured worse, especially to the left.)

The F-16 file's speed brake has no aerodynamic effect (its drag and moment terms read
``fcs/speedbrake-pos-rad``, which nothing writes), so idle thrust is all the deceleration there
is (about 1 m/s^2 at 121-148 m/s); the autopilot does not use it.

The choice of Python over a JSBSim system file was made by measurement (see
``benchmarks/bench_sim.py``): the loop costs a few microseconds per frame against ~11-17 for the
F-16 step itself, and loading an extra system into the wheel's unmodified F-16 is not possible
through the Python API."""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import pairwise
from math import atan, cos, sin, sqrt, tan

G = 9.80665
FT = 0.3048
_PI = math.pi
_TWO_PI = 2.0 * math.pi
_ROLL_NORM = 0.31821  # fcs/roll-rate-norm gain of the F-16 file


@dataclass(frozen=True)
class ReferenceModel:
    """Model (1) as the autopilot's reference: the airframe's planning parameters.

    The turn-rate limit is ``turn_rate_max_dps``, or, with a schedule, a function of airspeed and
    altitude: ``schedule_rates_dps[i][j]`` at ``schedule_altitudes_m[i]`` and
    ``schedule_speeds_mps[j]`` (both increasing), interpolated linearly in airspeed and in altitude
    and held constant beyond the ends. A schedule lets the reference turn at a fixed fraction of
    what the airframe can sustain at every speed and altitude (:mod:`sitl_bridge.identify`)."""

    alpha_theta: float = 1.0  # 1/s
    alpha_v: float = 0.035  # 1/s
    turn_rate_max_dps: float = 13.5
    v_min_mps: float = 121.0
    v_max_mps: float = 148.0
    schedule_speeds_mps: tuple[float, ...] = ()
    schedule_altitudes_m: tuple[float, ...] = ()
    schedule_rates_dps: tuple[tuple[float, ...], ...] = ()

    def __post_init__(self) -> None:
        sp, al, rt = self.schedule_speeds_mps, self.schedule_altitudes_m, self.schedule_rates_dps
        if not (sp or al or rt):
            return
        if len(rt) != len(al) or any(len(row) != len(sp) for row in rt) or not sp or not al:
            raise ValueError("turn-rate schedule: one row of rates per altitude, one per speed")
        if any(b <= a for a, b in pairwise(sp)) or any(b <= a for a, b in pairwise(al)):
            raise ValueError("turn-rate schedule: speeds and altitudes must increase")
        if any(not (r > 0.0) for row in rt for r in row):
            raise ValueError("turn-rate schedule: rates must be positive")

    def speed_row(self, altitude_m: float) -> tuple[float, ...]:
        """The schedule's turn-rate limits (deg/s) at ``altitude_m``, one per schedule speed
        (empty without a schedule)."""
        al, rt = self.schedule_altitudes_m, self.schedule_rates_dps
        if not al:
            return ()
        if altitude_m <= al[0]:
            return rt[0]
        for k in range(1, len(al)):
            if altitude_m <= al[k]:
                w = (altitude_m - al[k - 1]) / (al[k] - al[k - 1])
                return tuple((1.0 - w) * a + w * b for a, b in zip(rt[k - 1], rt[k], strict=True))
        return rt[-1]

    def turn_rate_dps(self, speed_mps: float, altitude_m: float) -> float:
        """The turn-rate limit at this airspeed and altitude (deg/s)."""
        row = self.speed_row(altitude_m)
        if not row:
            return self.turn_rate_max_dps
        return _interp(speed_mps, self.schedule_speeds_mps, row)


def _interp(x: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    """Piecewise-linear interpolation, constant beyond the ends."""
    if x <= xs[0]:
        return ys[0]
    for k in range(1, len(xs)):
        if x <= xs[k]:
            w = (x - xs[k - 1]) / (xs[k] - xs[k - 1])
            return ys[k - 1] + w * (ys[k] - ys[k - 1])
    return ys[-1]


@dataclass(frozen=True)
class AutopilotGains:
    """Tuning of :class:`F16Autopilot` (SI units, radians)."""

    # reference tracking: heading
    t_lead_s: float = 1.3  # s, lead of the turn-rate feedforward on the reference
    k_e: float = 1.29  # 1/s, heading error to turn rate
    k_r: float = 0.55  # turn-rate error (psi_ref' - psi') to turn rate
    resync_heading_deg: float = 25.0
    catch_up_dps: float = 13.0  # limit of the feedback part of the turn-rate command
    bank_max_deg: float = 83.0  # geometric bank limit
    # roll
    k_phi: float = 4.6  # 1/s, bank error to roll-rate command
    roll_rate_max_dps: float = 120.0
    roll_accel_dps2: float = 100.0  # deceleration of the roll-rate command near the bank
    k_p: float = 0.0  # aileron per rad/s roll-rate error
    k_pb: float = 1.0  # aileron per rad/s of roll rate beyond the command (braking only)
    ki_phi: float = 0.1  # aileron per rad*s of bank error
    # pitch
    k_n: float = 0.3  # elevator per g of load-factor error
    ki_n: float = 0.28  # elevator per g*s
    k_q: float = 0.8  # elevator per rad/s of pitch-rate deviation
    alpha_max_deg: float = 25.0
    k_alpha: float = 0.3  # g per deg of alpha beyond the limit
    n_max: float = 7.0
    k_pull: float = 0.0  # share of the turn's load factor pulled ahead of the bank
    n_over: float = 1.4  # cap of the load factor over the commanded turn's
    n_min: float = -1.0
    t_nlead: float = 0.8  # s, bank prediction (phi + p t) for the level-turn load factor
    cc_alt: float = 0.4  # floor of cos(bank) cos(pitch) dividing the altitude correction
    # altitude
    k_h: float = 0.5  # 1/s, altitude error to vertical-speed command
    hdot_max: float = 20.0  # m/s
    k_hd: float = 0.5  # 1/s, vertical-speed error to vertical acceleration
    ki_h: float = 0.02  # 1/s^2 integral of altitude error (m/s^2 per m*s)
    # speed
    resync_speed_mps: float = 6.0
    k_v: float = 0.08  # throttle per m/s
    ki_v: float = 0.02  # throttle per m
    k_acc: float = 0.06  # throttle per m/s^2 of reference acceleration
    thr_n2: float = 0.04  # throttle per (n^2 - 1) feedforward for induced drag
    thr_trim: float = 0.2
    tau_r: float = 1.5  # s, yaw-damper washout
    w_rlp: float = 0.0  # weight of the washout (vs the kinematic yaw rate) in the cancel
    k_beta: float = 0.0  # rudder per rad of sideslip
    k_ari: float = -36.0  # rudder per aileron (pro-roll: sideslip helps the roll)
    ari_mix: float = 1.0  # pro-roll rudder from the aileron (1) or the roll-rate error (0)
    k_rcancel: float = 100.0  # rudder per rad/s: cancels the yaw damper about the coordinated rate
    # yaw in a steady turn (bank error below blend_phi_deg): the roll-in's pro-roll rudder and
    # coordinated-yaw cancel cost lift and thrust at the edge of the envelope, so the rudder
    # blends to these (a washout damper and no aileron-rudder interconnect) as the bank settles
    k_ari_ss: float = 0.0
    w_rlp_ss: float = 1.0
    k_rcancel_ss: float = 9.54
    blend_phi_deg: float = 10.0
    # adaptive bank limit (thrust and lift limits)
    k_bank_h: float = 0.01  # rad/s of bank limit per m of altitude deficit at the alpha limit
    k_bank_v: float = 0.02  # rad/s of bank limit per m/s of speed deficit at full throttle
    dv_tol: float = 1.0  # m/s
    k_bank_up: float = 0.05  # rad/s, recovery of the bank limit while thrust is in hand


def predicted_rate(err: float, alpha: float, wmax: float, ahead_s: float) -> float:
    """Model (1)'s heading rate ``ahead_s`` from now, from the current heading error ``err``
    (rad) under a constant command: saturated at ``wmax`` while ``alpha |err| > wmax``, then an
    exponential decay."""
    if ahead_s <= 0.0:
        r = alpha * err
        return wmax if r > wmax else (-wmax if r < -wmax else r)
    a_err = abs(err)
    sign = 1.0 if err >= 0.0 else -1.0
    knee = wmax / alpha  # error at which the rate leaves the limit
    if a_err > knee:
        t_sat = (a_err - knee) / wmax
        if ahead_s <= t_sat:
            return sign * wmax
        return sign * wmax * math.exp(-alpha * (ahead_s - t_sat))
    return alpha * err * math.exp(-alpha * ahead_s)


# the gains and reference-model parameters step() uses, in the order it unpacks them
_STEP_GAINS = (
    "resync_speed_mps",
    "t_lead_s",
    "thr_trim",
    "k_acc",
    "thr_n2",
    "k_v",
    "ki_v",
    "dv_tol",
    "k_bank_v",
    "k_bank_h",
    "k_bank_up",
    "k_e",
    "k_r",
    "k_phi",
    "ki_phi",
    "k_p",
    "k_pb",
    "k_h",
    "hdot_max",
    "ki_h",
    "k_hd",
    "k_pull",
    "n_over",
    "n_max",
    "n_min",
    "t_nlead",
    "cc_alt",
    "k_alpha",
    "ki_n",
    "k_n",
    "k_q",
    "tau_r",
    "k_rcancel",
    "w_rlp",
    "k_beta",
    "k_ari",
    "ari_mix",
    "k_ari_ss",
    "w_rlp_ss",
    "k_rcancel_ss",
)
_STEP_REF = (
    "v_min_mps",
    "v_max_mps",
    "alpha_v",
    "alpha_theta",
)


class F16Autopilot:
    """Model-following heading / airspeed / altitude autopilot on one ``jsbsim.FGFDMExec``
    (already loaded and initialised). Call :meth:`step` once before every ``fdm.run()``."""

    __slots__ = (
        "_bank_lim",
        "_bank_thrust",
        "_decay_v",
        "_gk",
        "_i_h",
        "_i_n",
        "_i_phi",
        "_i_v",
        "_in",
        "_k",
        "_out",
        "_r_lp",
        "_rk",
        "_row",
        "_row_alt",
        "active",
        "alt_c",
        "bank_override",
        "dt",
        "gains",
        "heading_c",
        "n_override",
        "psi_ref",
        "ref",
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
        "aero/beta-rad",
    )
    _WRITE = (
        "fcs/aileron-cmd-norm",
        "fcs/elevator-cmd-norm",
        "fcs/rudder-cmd-norm",
        "fcs/throttle-cmd-norm",
        "fcs/speedbrake-cmd-norm",
    )

    def __init__(
        self,
        fdm: object,
        gains: AutopilotGains | None = None,
        dt: float = 1 / 120,
        reference: ReferenceModel | None = None,
    ) -> None:
        self.gains = gains or AutopilotGains()
        self.ref = reference or ReferenceModel()
        self.dt = dt
        self._decay_v = math.exp(-self.ref.alpha_v * dt)
        g, rad = self.gains, math.radians
        if not g.blend_phi_deg > 0.0:
            raise ValueError(f"blend_phi_deg must be positive, not {g.blend_phi_deg}")
        # constants of step(), read once (gains and reference are frozen): attribute look-ups
        # are a good part of the loop's cost
        self._gk = tuple(getattr(g, n) for n in _STEP_GAINS)
        self._rk = tuple(getattr(self.ref, n) for n in _STEP_REF)
        self._k = (
            rad(self.ref.turn_rate_max_dps),
            rad(g.resync_heading_deg),
            rad(g.bank_max_deg),
            rad(g.alpha_max_deg),
            rad(g.catch_up_dps),
            rad(g.roll_rate_max_dps),
            2.0 * rad(g.roll_accel_dps2),
            1.0 / rad(g.blend_phi_deg),
        )
        pm = fdm.get_property_manager()  # type: ignore[attr-defined]
        self._in = tuple(pm.get_node(n, True) for n in self._READ)
        self._out = tuple(pm.get_node(n, True) for n in self._WRITE)
        self.active = True
        fdm["fcs/fbw-override"] = 1.0  # type: ignore[index]
        self._out[4].set_double_value(0.0)  # speed brake: no aerodynamic effect in the file
        self.heading_c = 0.0
        self.speed_c = 0.0
        self.alt_c = 0.0
        self.psi_ref = 0.0
        self.v_ref = 0.0
        self.n_override: float | None = None
        self.bank_override: float | None = None  # rad; fixed bank (measurements only)
        self._row: tuple[float, ...] = ()  # scheduled turn-rate limits (rad/s) near _row_alt
        self._row_alt = math.nan
        self._i_h = 0.0
        self._i_n = 0.0
        self._i_phi = 0.0
        self._i_v = 0.0
        self._r_lp = 0.0
        self._bank_lim = math.radians(self.gains.bank_max_deg)
        self._bank_thrust = self._bank_lim
        self.capture()

    def capture(self, elevator: float = 0.0, throttle: float | None = None) -> None:
        """Hold the current state (heading, speed, altitude), put the reference model on it and
        initialise the integrators (``elevator``: trimmed elevator command, ``throttle``: trimmed
        throttle command)."""
        vals = [n.get_double_value() for n in self._in]
        self.heading_c = vals[1]
        self.speed_c = vals[0] * FT
        self.psi_ref = vals[1]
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
        level to hold. Heading and speed are reached the way the reference model says."""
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
        """One 120 Hz frame: advance the reference model, then the loops."""
        if not self.active:
            return
        (
            resync_speed_mps,
            t_lead_s,
            thr_trim,
            k_acc,
            thr_n2,
            k_v,
            ki_v,
            dv_tol,
            k_bank_v,
            k_bank_h,
            k_bank_up,
            k_e,
            k_r,
            k_phi,
            ki_phi,
            k_p,
            k_pb,
            k_h,
            hdot_max,
            ki_h,
            k_hd,
            k_pull,
            n_over,
            n_max,
            n_min,
            t_nlead,
            cc_alt,
            k_alpha,
            ki_n,
            k_n,
            k_q,
            tau_r,
            k_rcancel,
            w_rlp,
            k_beta,
            k_ari,
            ari_mix,
            k_ari_ss,
            w_rlp_ss,
            k_rcancel_ss,
        ) = self._gk
        v_min_mps, v_max_mps, alpha_v, alpha_theta = self._rk
        dt = self.dt
        wmax, lim_h, bmax, alpha_lim, fb_max, pmax, two_acc, inv_blend = self._k
        i = self._in
        v = i[0].get_double_value() * FT
        if self.ref.schedule_speeds_mps:  # the limit where the aircraft is (row every 10 m)
            h_now = i[4].get_double_value() * FT
            if not abs(h_now - self._row_alt) < 10.0:
                self._row_alt = h_now
                self._row = tuple(math.radians(r) for r in self.ref.speed_row(h_now))
            wmax = _interp(v, self.ref.schedule_speeds_mps, self._row)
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
        beta = i[13].get_double_value() if k_beta else 0.0  # unused at the default gains
        if v < 30.0:
            v = 30.0
        cphi = cos(phi)
        sphi = sin(phi)
        cth = cos(theta)

        # ---- reference model (1): speed (exact step of the linear lag), re-synchronised
        vbar = self.speed_c
        if vbar < v_min_mps:
            vbar = v_min_mps
        elif vbar > v_max_mps:
            vbar = v_max_mps
        v_ref = self.v_ref
        lim = resync_speed_mps
        if v_ref > v + lim:
            v_ref = v + lim
        elif v_ref < v - lim:
            v_ref = v - lim
        vdot_ref = alpha_v * (vbar - v_ref)
        v_ref = vbar + (v_ref - vbar) * self._decay_v
        self.v_ref = v_ref

        # ---- reference model (1): heading, re-synchronised
        psi_ref = self.psi_ref
        e_psi = (psi_ref - psi + _PI) % _TWO_PI - _PI
        if e_psi > lim_h:
            psi_ref = psi + lim_h
            e_psi = lim_h
        elif e_psi < -lim_h:
            psi_ref = psi - lim_h
            e_psi = -lim_h
        e_cmd = (self.heading_c - psi_ref + _PI) % _TWO_PI - _PI
        r_ref = alpha_theta * e_cmd
        if r_ref > wmax:
            r_ref = wmax
        elif r_ref < -wmax:
            r_ref = -wmax
        r_lead = predicted_rate(e_cmd, alpha_theta, wmax, t_lead_s)
        self.psi_ref = psi_ref + r_ref * dt
        e_psi += r_ref * dt  # still within +-pi (|e_psi| <= resync limit)

        # ---- airspeed: throttle = trim + feedforward + PI on the reference
        ev = v_ref - v
        n_est = nz if nz > 1.0 else 1.0
        thr_ff = thr_trim + k_acc * vdot_ref + thr_n2 * (n_est * n_est - 1.0)
        thr = thr_ff + k_v * ev + self._i_v
        sat_hi = thr >= 1.0
        if thr > 1.0:
            thr = 1.0
        elif thr < 0.0:
            thr = 0.0
        if not ((sat_hi and ev > 0.0) or (thr <= 0.0 and ev < 0.0)):
            self._i_v += ki_v * ev * dt

        # ---- bank limit, adaptive: give bank back when the turn is not sustainable, i.e. at full
        # throttle with airspeed decaying (thrust limit) or at the alpha limit below the target
        # altitude (lift limit); take it again while thrust and alpha are in hand.
        eh = self.alt_c - h
        deficit = 0.0
        if sat_hi and ev > dv_tol:
            deficit = k_bank_v * (ev - dv_tol)
        if alpha > alpha_lim - 0.02 and eh > 3.0:
            deficit += k_bank_h * (eh - 3.0)
        if deficit > 0.0:
            self._bank_thrust -= deficit * dt
        elif thr < 0.97 and alpha < alpha_lim - 0.03:
            self._bank_thrust += k_bank_up * dt
        if self._bank_thrust > bmax:
            self._bank_thrust = bmax
        elif self._bank_thrust < 0.35:
            self._bank_thrust = 0.35
        blim = self._bank_thrust
        self._bank_lim = blim

        # ---- heading: reference turn rate (with lead) + heading-error feedback -> bank
        psi_dot = (q * sphi + r * cphi) / cth  # Euler heading rate
        fb = k_e * e_psi + k_r * (r_ref - psi_dot)
        if fb > fb_max:
            fb = fb_max
        elif fb < -fb_max:
            fb = -fb_max
        omega_c = r_lead + fb
        # vertical specific force not carried by Nz (thrust + lift along body x when pitched up,
        # side force): the turn rate at bank phi is g (1 - c_v) tan(phi) / (V cos(theta))
        c_v = sin(theta) * nx - sphi * cth * ny
        f_v = 1.0 - c_v
        if f_v < 0.5:
            f_v = 0.5
        elif f_v > 1.2:
            f_v = 1.2
        phi_c = atan(omega_c * v * cth / (G * f_v))
        if self.bank_override is not None:
            phi_c = self.bank_override
        elif phi_c > blim:
            phi_c = blim
        elif phi_c < -blim:
            phi_c = -blim

        # ---- roll
        e_phi = phi_c - phi
        # linear near the command, a constant-deceleration (square-root) law further out
        a_e = abs(e_phi)
        p_mag = k_phi * a_e
        p_dec = sqrt(two_acc * a_e)
        if p_dec < p_mag:
            p_mag = p_dec
        p_c = p_mag if e_phi >= 0.0 else -p_mag
        if p_c > pmax:
            p_c = pmax
        elif p_c < -pmax:
            p_c = -pmax
        self._i_phi += ki_phi * e_phi * dt
        if self._i_phi > 0.2:
            self._i_phi = 0.2
        elif self._i_phi < -0.2:
            self._i_phi = -0.2
        # the file's roll channel is a roll-rate command (stick 1 = 1 / 0.31821 rad/s)
        e_p = p_c - p
        ail = _ROLL_NORM * p_c + k_p * e_p + self._i_phi
        if e_p * p < 0.0 and phi * p > 0.0:  # rolling out to a bank faster than commanded
            ail += k_pb * e_p
        if ail > 1.0:
            ail = 1.0
        elif ail < -1.0:
            ail = -1.0

        # ---- altitude -> load factor
        hdot_c = k_h * eh
        if hdot_c > hdot_max:
            hdot_c = hdot_max
        elif hdot_c < -hdot_max:
            hdot_c = -hdot_max
        i_h = self._i_h + ki_h * eh * dt
        if i_h > 3.0:
            i_h = 3.0
        elif i_h < -3.0:
            i_h = -3.0
        self._i_h = i_h
        az_c = k_hd * (hdot_c - hdot) + i_h
        cc = cphi * cth
        if cc < 0.15:
            cc = 0.15
        av = 1.0 + az_c / G - c_v
        # level-turn load factor at the bank t_nlead ahead (rolling in, at most the command), so
        # that the g builds with the bank and not before it; the altitude correction is divided
        # by cos(bank) only down to cc_alt, so that it cannot take a steep turn's g away
        ccl = cc
        phi_p = phi + p * t_nlead
        if phi_p * phi_p > phi * phi:  # rolling in
            if phi_p * phi_c > phi_c * phi_c:
                phi_p = phi_c
            c_p = cos(phi_p) * cth
            if c_p < ccl:
                ccl = c_p if c_p > 0.15 else 0.15
        n_c = (1.0 - c_v) / ccl + (az_c / G) / (cc if cc > cc_alt else cc_alt)
        if self.bank_override is None:
            # the load factor of the commanded turn: pull part of it before the bank is there
            # (roll-in), and never much more (a bank beyond the command must not become g)
            n_h = v * omega_c / G
            n_turn = sqrt(n_h * n_h + av * av)
            if n_turn > n_c:
                n_c += k_pull * (n_turn - n_c)
            elif n_c > n_over * n_turn:
                n_c = n_over * n_turn
        if n_c > n_max:
            n_c = n_max
        elif n_c < n_min:
            n_c = n_min

        if self.n_override is not None:
            n_c = self.n_override

        # ---- pitch: load factor PI, q damping, alpha limiter (min select)
        e_n = n_c - nz
        e_a = k_alpha * (alpha_lim - alpha) * (180.0 / _PI)
        if e_a < e_n:
            e_n = e_a
        q_kin = G * (nz - cth * cphi) / v
        self._i_n -= ki_n * e_n * dt
        if self._i_n > 0.44:
            self._i_n = 0.44
        elif self._i_n < -1.0:
            self._i_n = -1.0
        elev = self._i_n - k_n * e_n + k_q * (q - q_kin)
        if elev > 0.44:
            elev = 0.44
        elif elev < -1.0:
            elev = -1.0

        # ---- yaw. The file's yaw damper (which cannot be overridden) drives the rudder with
        # about 0.1055 * (rudder_cmd + 100 r + 0.25 n_y); its 100 r term would fight any steady
        # turn. We cancel its low-pass part, so that it damps only r - r_lp (a washout damper).
        self._r_lp += (r - self._r_lp) * (dt / tau_r)
        r_kin = G * sphi * cth / v + p * tan(alpha)
        rud = (
            -k_rcancel * (w_rlp * self._r_lp + (1.0 - w_rlp) * r_kin)
            + k_beta * beta
            + k_ari * (ari_mix * ail + (1.0 - ari_mix) * _ROLL_NORM * (p_c - p))
        )
        w_tr = a_e * inv_blend  # 1 while rolling to a new bank, 0 once it is held
        if w_tr < 1.0:
            rud_ss = -k_rcancel_ss * (w_rlp_ss * self._r_lp + (1.0 - w_rlp_ss) * r_kin)
            rud_ss += k_ari_ss * ail
            rud = w_tr * rud + (1.0 - w_tr) * rud_ss

        out = self._out
        out[0].set_double_value(ail)
        out[1].set_double_value(elev)
        out[2].set_double_value(rud)
        out[3].set_double_value(thr)
