"""Model (1) fitted to step responses: the part of identification that needs no simulator.

Both identifications use it: the in-process one (:mod:`sitl_bridge.identify.flights`, JSBSim
under our autopilot) and the one over MAVLink (:mod:`sitl_bridge.identify.live`, any
fixed-wing in GUIDED). A :class:`Track` is one step response sampled at :data:`SAMPLE_HZ`
under one constant command; :func:`fit_heading` fits alpha_theta and the turn-rate limit to
heading tracks, :func:`fit_speed` alpha_v to speed tracks, both by least squares of model (1)
simulated from each track's first sample."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planners.model import lag_response

SAMPLE_HZ = 10
HEADING_STEPS_DEG = (10.0, 30.0, 90.0, 180.0)


def turn_speeds(v_min_mps: float, v_max_mps: float) -> tuple[float, float, float]:
    """The speeds of the turn measurements and heading steps: the ends of the range and its
    middle (rounded half up to a whole m/s)."""
    return (v_min_mps, float(math.floor(0.5 * (v_min_mps + v_max_mps) + 0.5)), v_max_mps)


def speed_steps(v_min_mps: float, v_max_mps: float) -> tuple[tuple[float, float], ...]:
    """The speed steps: middle to top, top to bottom, bottom to middle, middle to bottom, bottom
    to top."""
    lo, mid, hi = turn_speeds(v_min_mps, v_max_mps)
    return ((mid, hi), (hi, lo), (lo, mid), (mid, lo), (lo, hi))


@dataclass
class Track:
    """One step response sampled at SAMPLE_HZ: compass heading (deg), speed (m/s), altitude."""

    kind: str
    altitude_m: float
    heading_cmd_deg: float
    speed_cmd_mps: float
    t: np.ndarray
    heading_deg: np.ndarray
    speed_mps: np.ndarray
    alt_m: np.ndarray


# ------------------------------------------------------------------ model (1) on the tracks


def model_heading(track: Track, alpha_theta: float, rate_max_dps: float) -> np.ndarray:
    """Model (1)'s heading (compass deg, unwrapped) from the track's first sample under its
    constant heading command (fine Euler, 100 Hz). Written out in plain floats on purpose: the
    fit evaluates it thousands of times, and :func:`planners.model.model1_rates` on numpy
    scalars costs about 20 times more per step."""
    sub = 10
    h = 1.0 / (SAMPLE_HZ * sub)
    psi = float(track.heading_deg[0])
    out = np.empty(len(track.t))
    out[0] = psi
    cmd = track.heading_cmd_deg
    for k in range(1, len(track.t)):
        for _ in range(sub):
            e = (cmd - psi + 180.0) % 360.0 - 180.0
            r = alpha_theta * e
            r = min(max(r, -rate_max_dps), rate_max_dps)
            psi += r * h
        out[k] = psi
    return out


def model_heading_grid(track: Track, alphas: np.ndarray, rates_dps: np.ndarray) -> np.ndarray:
    """:func:`model_heading` for many (alpha_theta, rate limit) pairs at once (one row each):
    the same operations in the same order on float64 arrays, so each row is bit for bit what
    :func:`model_heading` gives for its pair, in a fraction of the time."""
    sub = 10
    h = 1.0 / (SAMPLE_HZ * sub)
    a = np.asarray(alphas, dtype=float)
    w = np.asarray(rates_dps, dtype=float)
    psi = np.full(a.shape, float(track.heading_deg[0]))
    out = np.empty((len(a), len(track.t)))
    out[:, 0] = psi
    cmd = float(track.heading_cmd_deg)
    for k in range(1, len(track.t)):
        for _ in range(sub):
            e = (cmd - psi + 180.0) % 360.0 - 180.0
            r = np.minimum(np.maximum(a * e, -w), w)
            psi = psi + r * h
        out[:, k] = psi
    return out


def model_speed(track: Track, alpha_v: float) -> np.ndarray:
    """Model (1)'s speed from the track's first sample under its constant speed command (the
    lag's exact solution, :func:`planners.model.lag_response`)."""
    return lag_response(float(track.speed_mps[0]), track.speed_cmd_mps, alpha_v, track.t)


def heading_residual(track: Track, alpha_theta: float, rate: float) -> np.ndarray:
    """Measured minus model (1) heading (deg, wrapped to -180..180) along ``track``."""
    m = model_heading(track, alpha_theta, rate)
    return (track.heading_deg - m + 180.0) % 360.0 - 180.0


def fit_heading(
    tracks: Sequence[Track],
    alpha_range: tuple[float, float] = (0.2, 2.0),
    rate_range_dps: tuple[float, float] = (8.0, 26.0),
    rounds: int = 3,
) -> tuple[float, float, float]:
    """Least squares over (alpha_theta, turn-rate limit): a coarse 10 x 10 grid over
    ``alpha_range`` and ``rate_range_dps``, then ``rounds - 1`` finer 9 x 9 grids around the
    best (each 1.5 steps of the grid before either way). The defaults are the in-process
    identification's (the F-16's band); identification over MAVLink gives the band around the
    turn rate it measured and more rounds. Returns (alpha_theta, rate_max_dps, rms_deg)."""

    def costs(a: np.ndarray, w: np.ndarray) -> list[float]:
        """The squared heading error summed over the tracks, for each pair (a[i], w[i]),
        added up in the same order as one pair at a time would."""
        total: list[Any] = [0] * len(a)
        for tr in tracks:
            res = (tr.heading_deg - model_heading_grid(tr, a, w) + 180.0) % 360.0 - 180.0
            sq = res**2
            for i in range(len(a)):
                total[i] = total[i] + np.sum(sq[i])
        return [float(c) for c in total]

    best = (math.inf, 1.0, 15.0)
    a_grid = np.linspace(alpha_range[0], alpha_range[1], 10)
    w_grid = np.linspace(rate_range_dps[0], rate_range_dps[1], 10)
    for _ in range(rounds):
        pairs = [(float(a), float(w)) for a in a_grid for w in w_grid]  # the scan's order
        cs = costs(np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs]))
        for c, (a, w) in zip(cs, pairs, strict=True):
            if c < best[0]:
                best = (c, a, w)
        da = (a_grid[1] - a_grid[0]) * 1.5
        dw = (w_grid[1] - w_grid[0]) * 1.5
        a_grid = np.linspace(max(0.05, best[1] - da), best[1] + da, 9)
        w_grid = np.linspace(max(1.0, best[2] - dw), best[2] + dw, 9)
    n = sum(len(tr.t) for tr in tracks)
    return best[1], best[2], math.sqrt(best[0] / n)


def fit_speed(tracks: Sequence[Track]) -> tuple[float, float]:
    """Least squares over alpha_v (golden-section on a bracket). Returns (alpha_v, rms_mps)."""

    def cost(a: float) -> float:
        return float(sum(np.sum((tr.speed_mps - model_speed(tr, a)) ** 2) for tr in tracks))

    lo, hi = 0.02, 1.0
    gr = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = hi - gr * (hi - lo), lo + gr * (hi - lo)
    for _ in range(60):
        if cost(c) < cost(d):
            hi = d
        else:
            lo = c
        c, d = hi - gr * (hi - lo), lo + gr * (hi - lo)
    a = 0.5 * (lo + hi)
    n = sum(len(tr.t) for tr in tracks)
    return a, math.sqrt(cost(a) / n)


def track_rms(track: Track, alpha_theta: float, rate_dps: float, alpha_v: float) -> float:
    """RMS of model (1) against one track (deg for a heading track, m/s for a speed track)."""
    if track.kind == "heading":
        return float(np.sqrt(np.mean(heading_residual(track, alpha_theta, rate_dps) ** 2)))
    return float(np.sqrt(np.mean((track.speed_mps - model_speed(track, alpha_v)) ** 2)))


def track_step(track: Track) -> float:
    """The step a track answers: degrees for heading, m/s for speed (from its first sample)."""
    if track.kind == "heading":
        return float((track.heading_cmd_deg - track.heading_deg[0] + 180.0) % 360.0 - 180.0)
    return float(track.speed_cmd_mps - track.speed_mps[0])


def heading_rms(tracks: Sequence[Track], alpha_theta: float, rate_dps: float) -> float:
    """RMS (deg) of model (1) over all samples of the heading tracks."""
    n = sum(len(tr.t) for tr in tracks)
    total = sum(float(np.sum(heading_residual(tr, alpha_theta, rate_dps) ** 2)) for tr in tracks)
    return math.sqrt(total / n)


def resample(
    times_s: Sequence[float], values: Sequence[float], t0_s: float, duration_s: float,
    angle: bool = False,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Samples at irregular ``times_s`` as a :data:`SAMPLE_HZ` series from ``t0_s`` for
    ``duration_s`` (linear interpolation; ``angle``: compass degrees, unwrapped first and
    wrapped back). Returns (t from 0, values)."""
    ts = np.asarray(times_s, dtype=float)
    vs = np.asarray(values, dtype=float)
    n = math.floor(duration_s * SAMPLE_HZ + 1e-9) + 1
    grid = t0_s + np.arange(n) / SAMPLE_HZ
    if angle:
        vs = np.degrees(np.unwrap(np.radians(vs)))
    out = np.interp(grid, ts, vs)
    if angle:
        out = out % 360.0
    return grid - t0_s, out


def plain(value: Any) -> Any:
    """YAML-safe floats and lists (from tuples and numpy scalars)."""
    if isinstance(value, dict):
        return {k: plain(x) for k, x in value.items()}
    if isinstance(value, (tuple, list)):
        return [plain(x) for x in value]
    return float(value)
