"""Identify model (1) for a JSBSim airframe flown by our autopilot.

:func:`identify` first measures, per speed and altitude, the airframe's best sustained level
turn (:func:`best_level_turn`: the highest turn rate among level turns that still hold airspeed
with at most full afterburner and altitude, alpha within its limit). The autopilot is
model-following (:mod:`sitl_bridge.world.autopilot`); its reference model is model (1) with a
turn-rate limit of ``turn_fraction`` times the lowest best turn in the band, or, scheduled on
airspeed and altitude, that fraction of the best turn at each point (unless a reference is
given). With that reference it flies heading steps (10, 30, 90,
180 deg, both ways, at 135 m/s) and speed steps across 121..148 m/s at each altitude, fits model
(1)'s alpha_theta, turn-rate limit and alpha_v by least squares of the simulated model against
the JSBSim tracks, and measures the sustained turn the autopilot flies when asked to turn
continuously. Planners get the fitted alpha_theta and alpha_v and, as ``turn_rate_max_dps``,
the lowest sustained turn over the speed range and altitude band (what the aircraft can always
do).

``turn_fraction`` trades the two things model (1) cannot have at once on this airframe: the jet
needs about 1.5 s to roll into a steep turn (roll acceleration about 100 deg/s^2 at full aileron)
while model (1) turns at its full rate at once, so a heading fit within 2 deg needs the margin of
a reference well below the airframe's best turn (default 0.7 of the lowest best turn: fit 1.9
deg, 62-70 % of the best turn), and turning at 90 % of the best leaves no margin to catch up that
lag (0.92 scheduled: 92 % everywhere, fit 4.6 deg).
README.md has the whole table.

:func:`write_identified` writes the result as YAML (by default ``<airframe>.yaml`` in the user's
aircraft folder, :func:`~sitl_bridge.airframes.user_aircraft_dir`, read before the shipped
``aircraft/``). The backend
(:class:`~sitl_bridge.world.jsbsim_backend.JSBSimBackend`) reads the reference model back
from the YAML, so it flies exactly the identified configuration.

Run: ``sitl-bridge identify f16 [--out FILE] [--fuel-lbs 500] [--turn-fraction F] [--scheduled]``
(its options are :mod:`sitl_bridge.cli.identify`'s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import jsbsim
import numpy as np
import yaml

from sitl_bridge.identify.fitting import (
    HEADING_STEPS_DEG,
    SAMPLE_HZ,
    Track,
    fit_heading,
    fit_speed,
    heading_residual,
    model_speed,
    plain,
    speed_steps,
    turn_speeds,
)
from sitl_bridge.identify.output import write_text
from sitl_bridge.world.autopilot import FT, AutopilotGains, F16Autopilot, ReferenceModel
from sitl_bridge.world.jsbsim_backend import RATE_HZ, init_f16, new_f16

TURN_SPEEDS_MPS = turn_speeds(121.0, 148.0)  # the built-in types' range: 121, 135, 148
TURN_FRACTION = 0.7  # reference turn-rate limit / best sustained turn (the lowest, or each one)
# Loop tuning for the fixed-bank best-turn measurement (airframe capability): the setpoint
# tuning's pro-roll rudder and coordinated-yaw cancel are for fast roll-in, not for holding a
# fixed bank at the edge of the envelope, where these measure the higher sustained turn.
MEASURE_GAINS = {
    "k_n": 0.5,
    "ki_n": 0.3,
    "k_q": 0.5,
    "k_h": 0.25,
    "k_hd": 0.8,
    "k_p": 0.25,
    "k_phi": 3.0,
    "roll_accel_dps2": 1e4,
    "k_ari": 0.0,
    "k_pb": 0.0,
    "t_nlead": 0.0,
    "cc_alt": 0.15,
    "w_rlp": 1.0,
    "k_rcancel": 9.54,
}


def _start(
    v: float,
    h: float,
    gains: AutopilotGains,
    fuel_lbs: float | None,
    reference: ReferenceModel | None = None,
) -> tuple[jsbsim.FGFDMExec, F16Autopilot]:
    fdm = new_f16()
    thr = init_f16(fdm, -33.95, 151.18, h, 0.0, v, fuel_lbs)
    ap = F16Autopilot(fdm, gains, 1.0 / RATE_HZ, reference)
    ap.capture(0.0, thr)
    ap.set_setpoint(0.0, v, h)
    for _ in range(2 * RATE_HZ):  # settle
        ap.step()
        fdm.run()
    return fdm, ap


def _fly(
    fdm: jsbsim.FGFDMExec, ap: F16Autopilot, duration_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    every = RATE_HZ // SAMPLE_HZ
    n = round(duration_s * SAMPLE_HZ)
    pm = fdm.get_property_manager()
    psi_n = pm.get_node("flight-path/psi-gt-rad")
    vt_n = pm.get_node("velocities/vt-fps")
    h_n = pm.get_node("position/h-sl-meters")
    hd = np.empty(n + 1)
    sp = np.empty(n + 1)
    al = np.empty(n + 1)
    hd[0], sp[0], al[0] = psi_n.get_double_value(), vt_n.get_double_value(), h_n.get_double_value()
    step, run = ap.step, fdm.run
    for k in range(1, n + 1):
        for _ in range(every):
            step()
            run()
        hd[k] = psi_n.get_double_value()
        sp[k] = vt_n.get_double_value()
        al[k] = h_n.get_double_value()
    return np.degrees(hd) % 360.0, sp * FT, al


def fly_heading_step(
    step_deg: float,
    v: float,
    h: float,
    gains: AutopilotGains,
    fuel_lbs: float | None = None,
    reference: ReferenceModel | None = None,
) -> Track:
    fdm, ap = _start(v, h, gains, fuel_lbs, reference)
    h0 = math.degrees(fdm["flight-path/psi-gt-rad"]) % 360.0
    cmd = (h0 + step_deg) % 360.0
    ap.set_setpoint(math.radians(cmd), v, h)
    dur = 25.0 + abs(step_deg) / 12.0
    hd, sp, al = _fly(fdm, ap, dur)
    t = np.arange(len(hd)) / SAMPLE_HZ
    return Track("heading", h, cmd, v, t, hd, sp, al)


def fly_speed_step(
    v0: float,
    v1: float,
    h: float,
    gains: AutopilotGains,
    fuel_lbs: float | None = None,
    reference: ReferenceModel | None = None,
) -> Track:
    fdm, ap = _start(v0, h, gains, fuel_lbs, reference)
    h0 = math.degrees(fdm["flight-path/psi-gt-rad"]) % 360.0
    ap.set_setpoint(math.radians(h0), v1, h)
    hd, sp, al = _fly(fdm, ap, 40.0)
    t = np.arange(len(hd)) / SAMPLE_HZ
    return Track("speed", h, h0, v1, t, hd, sp, al)


# ------------------------------------------------------------------ turn performance


def _turn(
    fdm: jsbsim.FGFDMExec, ap: F16Autopilot, v: float, h: float, duration_s: float, bank: bool
) -> dict[str, float]:
    """Fly a right turn for ``duration_s``: with a fixed bank (``ap.bank_override`` set by the
    caller) or continuously commanded (heading setpoint kept 170 deg ahead). Rates and errors
    over the last half."""
    pm = fdm.get_property_manager()
    psi_n = pm.get_node("flight-path/psi-gt-rad")
    vt_n = pm.get_node("velocities/vt-fps")
    h_n = pm.get_node("position/h-sl-meters")
    a_n = pm.get_node("aero/alpha-deg")
    n = round(duration_s * SAMPLE_HZ)
    psi = np.empty(n)
    vs = np.empty(n)
    hs = np.empty(n)
    al = np.empty(n)
    step, run = ap.step, fdm.run
    for k in range(n):
        if not bank:
            ap.set_setpoint(psi_n.get_double_value() + math.radians(170.0), v, h)
        for _ in range(RATE_HZ // SAMPLE_HZ):
            step()
            run()
        psi[k] = psi_n.get_double_value()
        vs[k] = vt_n.get_double_value() * FT
        hs[k] = h_n.get_double_value()
        al[k] = a_n.get_double_value()
    psi = np.unwrap(psi)
    m = n // 2
    rate = math.degrees((psi[-1] - psi[m]) / ((n - 1 - m) / SAMPLE_HZ))
    return {
        "rate_dps": rate,
        "speed_err_mps": float(np.mean(vs[m:]) - v),
        "speed_end_err_mps": float(vs[-1] - v),
        "alt_err_max_m": float(np.max(np.abs(hs - h))),
        "alpha_max_deg": float(np.max(al[m:])),
    }


BANK_SCAN_DEG = tuple(float(b) for b in range(70, 89))
RATE_SCAN_DPS = tuple(14.0 + 0.5 * k for k in range(21))


def _sustained_ok(r: dict[str, float], alpha_max_deg: float) -> bool:
    """A level turn that holds its speed (within 1 m/s, on average and at the end) and altitude
    (within 15 m) with alpha within its limit."""
    return (
        abs(r["speed_err_mps"]) < 1.0
        and abs(r["speed_end_err_mps"]) < 1.0
        and r["alt_err_max_m"] < 15.0
        and r["alpha_max_deg"] < alpha_max_deg + 0.5
    )


def best_level_turn(
    v: float, h: float, gains: AutopilotGains, fuel_lbs: float | None = None
) -> tuple[float, float]:
    """The airframe's best sustained level turn at (v, h): the highest turn rate among level turns
    that hold speed (at most full afterburner) and altitude with alpha within its limit, i.e. the
    edge of the envelope where thrust or alpha runs out. Two scans, flown for 45 s and 60 s:
    a fixed bank (70..88 deg by 1 deg, then by 0.25 deg around the best; :data:`MEASURE_GAINS`),
    and our autopilot asked to turn at a
    constant reference limit (14..24 deg/s, with the geometric bank limit raised to 88 deg).
    Returns (rate_dps, bank_deg of the best turn; nan for a turn from the second scan)."""
    best, best_bank = math.nan, math.nan
    fixed = replace(gains, **MEASURE_GAINS)

    def scan(banks: Sequence[float]) -> None:
        nonlocal best, best_bank
        for bank in banks:
            fdm, ap = _start(v, h, fixed, fuel_lbs)
            ap.bank_override = math.radians(bank)
            r = _turn(fdm, ap, v, h, 45.0, bank=True)
            if _sustained_ok(r, gains.alpha_max_deg) and not r["rate_dps"] <= best:
                best, best_bank = r["rate_dps"], bank

    scan(BANK_SCAN_DEG)
    if math.isfinite(best_bank):  # then 0.25 deg around the best
        centre = best_bank
        scan([centre + 0.25 * k for k in (-3, -2, -1, 1, 2, 3)])
    wide = replace(gains, bank_max_deg=88.0)
    for w in RATE_SCAN_DPS:
        fdm, ap = _start(v, h, wide, fuel_lbs, ReferenceModel(turn_rate_max_dps=w))
        r = _turn(fdm, ap, v, h, 60.0, bank=False)
        if _sustained_ok(r, gains.alpha_max_deg) and not r["rate_dps"] <= best:
            best, best_bank = r["rate_dps"], math.nan
    return best, best_bank


def sustained_turn(
    v: float,
    h: float,
    gains: AutopilotGains,
    fuel_lbs: float | None = None,
    reference: ReferenceModel | None = None,
) -> dict[str, float]:
    """Our autopilot asked to turn continuously (it turns at the reference's limit)."""
    fdm, ap = _start(v, h, gains, fuel_lbs, reference)
    return _turn(fdm, ap, v, h, 60.0, bank=False)


# ------------------------------------------------------------------ main entry


def identify(
    airframe: str = "f16",
    altitudes_m: Sequence[float] = (1000.0, 1600.0),
    turn_altitudes_m: Sequence[float] | None = None,
    gains: AutopilotGains | None = None,
    fuel_lbs: float | None = None,
    v_min_mps: float = 121.0,
    v_max_mps: float = 148.0,
    reference: ReferenceModel | None = None,
    turn_fraction: float = TURN_FRACTION,
    scheduled: bool = False,
) -> dict[str, Any]:
    """Fly the turn-performance set and the step set and fit model (1). See the module doc.

    ``reference``: the autopilot's reference model; ``None`` takes the default alpha_theta and
    alpha_v of :class:`ReferenceModel`, the speed range given and a turn-rate limit of
    ``turn_fraction`` times the best sustained turn measured at :func:`turn_speeds` and
    ``turn_altitudes_m`` (default: ``altitudes_m``): one limit, from the lowest best turn (the
    airframe then answers like model (1) with one turn rate everywhere), or, ``scheduled``, a
    limit scheduled on airspeed and altitude from the best turn at each point."""
    if airframe != "f16":
        raise ValueError(f"only the f16 airframe has an autopilot here, not {airframe!r}")
    if not 0.0 < turn_fraction <= 1.0:
        raise ValueError(f"turn_fraction must be in (0, 1], not {turn_fraction}")
    if not 0.0 < v_min_mps < v_max_mps:
        raise ValueError(f"speed range must be 0 < v_min < v_max, not {v_min_mps}..{v_max_mps}")
    speeds = turn_speeds(v_min_mps, v_max_mps)
    g = gains or AutopilotGains()
    turn_alts = tuple(sorted(turn_altitudes_m if turn_altitudes_m is not None else altitudes_m))
    best: dict[str, float] = {}
    best_bank: dict[str, float | None] = {}
    for h in turn_alts:
        for v in speeds:
            key = f"v{v:.0f}_h{h:.0f}"
            rate, bank = best_level_turn(v, h, g, fuel_lbs)
            if not math.isfinite(rate):
                raise RuntimeError(f"no sustained level turn found at {v} m/s, {h} m")
            best[key] = round(rate, 2)
            best_bank[key] = round(bank, 2) if math.isfinite(bank) else None
    if reference is None:
        d = ReferenceModel()
        rows = tuple(
            tuple(round(turn_fraction * best[f"v{v:.0f}_h{h:.0f}"], 2) for v in speeds)
            for h in turn_alts
        )
        if scheduled:
            reference = ReferenceModel(
                alpha_theta=d.alpha_theta,
                alpha_v=d.alpha_v,
                turn_rate_max_dps=min(min(r) for r in rows),
                v_min_mps=v_min_mps,
                v_max_mps=v_max_mps,
                schedule_speeds_mps=speeds,
                schedule_altitudes_m=turn_alts,
                schedule_rates_dps=rows,
            )
        else:
            reference = ReferenceModel(
                alpha_theta=d.alpha_theta,
                alpha_v=d.alpha_v,
                turn_rate_max_dps=round(turn_fraction * min(best.values()), 1),
                v_min_mps=v_min_mps,
                v_max_mps=v_max_mps,
            )
    heading_tracks: list[Track] = []
    speed_tracks: list[Track] = []
    for h in altitudes_m:
        for s in HEADING_STEPS_DEG:
            for sign in (1.0, -1.0):
                step = sign * s if s < 180.0 else sign * 179.0
                heading_tracks.append(fly_heading_step(step, speeds[1], h, g, fuel_lbs, reference))
        for v0, v1 in speed_steps(v_min_mps, v_max_mps):
            speed_tracks.append(fly_speed_step(v0, v1, h, g, fuel_lbs, reference))
    alpha_theta, rate_fit, rms_h = fit_heading(heading_tracks)
    alpha_v, rms_v = fit_speed(speed_tracks)
    per_track = [
        {
            "kind": tr.kind,
            "altitude_m": tr.altitude_m,
            "step": round(
                float((tr.heading_cmd_deg - tr.heading_deg[0] + 180.0) % 360.0 - 180.0)
                if tr.kind == "heading"
                else float(tr.speed_cmd_mps - tr.speed_mps[0]),
                2,
            ),
            "rms": round(
                float(
                    np.sqrt(np.mean(heading_residual(tr, alpha_theta, rate_fit) ** 2))
                    if tr.kind == "heading"
                    else np.sqrt(np.mean((tr.speed_mps - model_speed(tr, alpha_v)) ** 2))
                ),
                3,
            ),
            "max_altitude_error_m": round(float(np.max(np.abs(tr.alt_m - tr.altitude_m))), 2),
        }
        for tr in heading_tracks + speed_tracks
    ]
    ours: dict[str, float] = {}
    ours_alt: dict[str, float] = {}
    for h in turn_alts:
        for v in speeds:
            key = f"v{v:.0f}_h{h:.0f}"
            st = sustained_turn(v, h, g, fuel_lbs, reference)
            ours[key] = round(st["rate_dps"], 2)
            ours_alt[key] = round(st["alt_err_max_m"], 2)
    step_alt = max(p["max_altitude_error_m"] for p in per_track)
    # planners get what the aircraft sustains everywhere in the band (altitude held)
    rate_plan = min(ours.values())
    n_h = sum(len(tr.t) for tr in heading_tracks)
    rms_plan = math.sqrt(
        sum(
            float(np.sum(heading_residual(tr, alpha_theta, rate_plan) ** 2))
            for tr in heading_tracks
        )
        / n_h
    )
    return {
        "airframe": airframe,
        "jsbsim_version": jsbsim.__version__,
        "fuel_lbs_per_internal_tank": fuel_lbs if fuel_lbs is not None else 1500.0,
        "altitudes_m": [float(a) for a in altitudes_m],
        "alpha_theta": round(alpha_theta, 4),
        "alpha_v": round(alpha_v, 4),
        "v_min_mps": v_min_mps,
        "v_max_mps": v_max_mps,
        "turn_rate_max_dps": round(rate_plan, 2),
        "fit_turn_rate_dps": round(rate_fit, 2),
        "reference_model": plain(asdict(reference)),
        "turn_fraction": turn_fraction,
        "turn_limit_scheduled": bool(reference.schedule_speeds_mps),
        "sustained_turn_rate_min_dps": round(min(ours.values()), 2),
        "fit_rms_heading_deg": round(rms_h, 3),
        "planning_rms_heading_deg": round(rms_plan, 3),
        "fit_rms_speed_mps": round(rms_v, 3),
        "max_altitude_error_m": round(max(step_alt, *ours_alt.values()), 2),
        "step_max_altitude_error_m": round(step_alt, 2),
        "best_turn_rate_dps": best,
        "best_turn_bank_deg": best_bank,
        "sustained_turn_rate_dps": ours,
        "sustained_turn_altitude_error_m": ours_alt,
        "sustained_fraction_of_best": {
            k: round(ours[k] / best[k], 3) if best[k] > 0 else None for k in best
        },
        "tracks": per_track,
    }


def write_identified(result: dict[str, Any], path: str | Path, command: str = "") -> None:
    """Write ``result`` as YAML (the model (1) parameters first), ``command`` (how it was made)
    in the header comment; written to a temporary file and renamed into place."""
    header = "# Model (1) identified for JSBSim's F-16 under our autopilot"
    header += f": {command}\n" if command else ".\n"
    write_text(Path(path), header + yaml.safe_dump(result, sort_keys=False))
