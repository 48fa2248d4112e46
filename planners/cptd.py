"""The paper's three time-optimal control problems (Section V), solved by CPTD with CasADi.

Problem 1: one vehicle to a target point, free terminal time, minimum time (constraint (7)).
Problem 2: one vehicle to a target point at a given terminal time T (the group's), minimum
           energy (:func:`planners.model.piece_energy`).
Problem 3: one vehicle to a circle of radius R around a target, tangentially, in a given
           direction of circulation (or the faster of the two), minimum time.

Two formulations:

``paper``
    Section V-B with Table IV's defaults: piecewise-constant heading and speed commands
    (theta_bar_j, v_bar_j), j = 1..n_p, each held for T/n_p, simulated with the step
    T/(n_p p); initial sigma = [0.148 km/s, 0 deg] (the heading command equal to the initial
    heading) and initial dt = 0.3 s. The lags are integrated exactly over every step and the
    position by Simpson's rule on the exact heading and speed profiles (RK4 on the lags diverges
    at these steps). Constraint (3) is imposed where it binds, at the start of every piece
    (|theta_dot| decays inside a piece), and (2) by bounding v_bar; the terminal constraint (7)
    is imposed component-wise (x, y), which has the same solutions but a non-degenerate gradient.
    With theta_bar constant over a piece the turn-rate limit caps each piece's heading change
    near turn_rate_max / alpha_theta (20 deg for Type 1), so this formulation cannot turn a
    vehicle around.

``default``
    Free switching times: ``N_PIECES`` pieces, each with its own duration, a constant heading
    *rate* (theta_bar = theta + rate / alpha_theta), decided as the piece's heading change with
    |change| <= turn_rate_max x duration, so (3) holds exactly, and a constant speed command in
    [v_min, v_max] (so (2) holds). Each piece is integrated exactly
    (:func:`planners.model.propagate_piece`), so the optimiser sees model (1) without
    discretisation error. For Problem 1 the project first tries the closed-form extremal
    (full-rate turn, its first part at v_min if that pays, then straight at v_max, with the
    speed lag), kept only when it satisfies Pontryagin's conditions for the speed command;
    otherwise (targets near or inside the turning circle) the NLP is solved from Dubins-type
    warm starts.

Each NLP is built once per (problem, formulation, size) and called with parameters.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca
import numpy as np

from planners.dubins import cs_to_circle
from planners.model import (
    TWO_PI,
    CommandPlan,
    RatePlan,
    State,
    VehicleType,
    piece_energy,
    propagate_piece,
    wrap_pi,
)

CASADI_OPS = SimpleNamespace(sin=ca.sin, cos=ca.cos, exp=ca.exp, where=ca.if_else, fabs=ca.fabs)

N_PIECES = 4
FORMULATIONS = ("default", "paper")
T_SCALE_S = 100.0  # durations are optimised in units of 100 s
POS_SCALE_M = 1000.0  # terminal residuals in km
MISS_TOL_M = 1.0  # a solution whose exact end state misses by more than this has failed
TANGENT_TOL_RAD = math.radians(0.1)

_IPOPT_OPTS = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": 0,
    "ipopt.tol": 1e-10,
    "ipopt.acceptable_tol": 1e-7,
    "ipopt.max_iter": 300,
    # Measured on 40 random cases (Problems 1-3, both types): mu_init 1e-2 solved all of them;
    # IPOPT's default 0.1 and the warm-start options (mu_init 1e-5, tiny bound pushes) both
    # failed 9-10 of 40 Problem-2 cases and strayed into looping local optima on Problem 1.
    "ipopt.mu_init": 1e-2,
}

# Parameter vector layout shared by every problem.
#  0 x0, 1 y0, 2 theta0, 3 v0  (position relative to the target/circle centre)
#  4 alpha_theta, 5 alpha_v, 6 v_min, 7 v_max, 8 w_max
#  9 T (Problem 2) | R (Problem 3)    10 circulation (Problem 3)
N_PARAMS = 11


@dataclass(frozen=True)
class Solution:
    """Answer to one time-optimal control problem. ``status`` is 'optimal', 'infeasible' or
    'failed'; ``time_s`` is None unless optimal. ``plan`` starts at the time the problem was
    posed (``RatePlan`` for the default formulation, ``CommandPlan`` for ``paper``)."""

    problem: int
    status: str
    formulation: str
    time_s: float | None
    plan: RatePlan | CommandPlan | None
    energy: float | None = None
    method: str = ""
    wall_s: float = 0.0
    message: str = ""
    circulation: int = 0

    @property
    def ok(self) -> bool:
        return self.status == "optimal"


def _params(
    state: State, center: tuple[float, float], vt: VehicleType, extra=0.0, circ=0.0
) -> np.ndarray:
    return np.array(
        [
            state.x_m - center[0],
            state.y_m - center[1],
            state.theta_rad,
            state.speed_mps,
            vt.alpha_theta,
            vt.alpha_v,
            vt.v_min_mps,
            vt.v_max_mps,
            vt.turn_rate_max_rps,
            extra,
            circ,
        ]
    )


def _terminal_residuals(problem: int, x, y, th, P):
    """Terminal constraints in km: the point (Problems 1, 2) or tangency to the circle (3)."""
    if problem == 3:
        radius, circ = P[9], P[10]
        radial = (x * ca.cos(th) + y * ca.sin(th)) / POS_SCALE_M
        along = (circ * (x * ca.sin(th) - y * ca.cos(th)) - radius) / POS_SCALE_M
        return [radial, along]
    return [x / POS_SCALE_M, y / POS_SCALE_M]


# --------------------------------------------------------------------------- default NLP


@functools.cache
def _default_nlp(problem: int, n: int = N_PIECES) -> ca.Function:
    # Each piece is parametrised by its heading change rather than its rate: a long straight's
    # rate moves its end by (length x duration) per unit, which made IPOPT crawl (measured on
    # 40 Problem-2 cases: median 17-27 ms with rates, 8-13 ms with heading changes).
    d = ca.SX.sym("d", n)  # heading change / (w_max T_SCALE_S); |d| <= s is constraint (3)
    q = ca.SX.sym("q", n)  # (v_bar - v_min) / (v_max - v_min), in [0, 1]
    s = ca.SX.sym("s", n)  # duration / T_SCALE_S
    P = ca.SX.sym("P", N_PARAMS)
    x, y, th, v = P[0], P[1], P[2], P[3]
    av, vmin, vmax, w = P[5], P[6], P[7], P[8]
    energy = 0
    for k in range(n):
        tau = s[k] * T_SCALE_S
        omega = d[k] * w * T_SCALE_S / (ca.fmax(tau, 0.0) + _TAU_EPS_S)
        vb = vmin + q[k] * (vmax - vmin)
        energy += piece_energy(v, omega, vb, tau, av, vmin, vmax, w, CASADI_OPS)
        x, y, th, v = propagate_piece(x, y, th, v, omega, vb, tau, av, CASADI_OPS)
    g = _terminal_residuals(problem, x, y, th, P)
    if problem == 2:
        # A tiny quadratic term keeps the Hessian regular in the directions of pieces that
        # collapse to zero duration (measured: fewer failed starts, faster solves).
        f = energy / T_SCALE_S + 1e-5 * ca.sumsqr(ca.vertcat(d, q))
        g.append(ca.sum1(s) - P[9] / T_SCALE_S)
    else:
        f = ca.sum1(s)
    g.extend([s - d, s + d])  # constraint (3): |heading change| <= w_max * duration
    nlp = {"x": ca.vertcat(d, q, s), "p": P, "f": f, "g": ca.vertcat(*g)}
    return ca.nlpsol(f"default_p{problem}", "ipopt", nlp, _IPOPT_OPTS)


_TAU_EPS_S = 1e-6  # with tau clipped at 0 (IPOPT relaxes bounds slightly), never divides by 0


def _default_bounds(n: int = N_PIECES) -> tuple[np.ndarray, np.ndarray]:
    lbx = np.concatenate([-np.full(n, 200.0), np.zeros(n), np.zeros(n)])
    ubx = np.concatenate([np.full(n, 200.0), np.ones(n), np.full(n, 200.0)])
    return lbx, ubx


def _constraint_bounds(problem: int, n: int = N_PIECES) -> tuple[np.ndarray, np.ndarray]:
    n_eq = 3 if problem == 2 else 2
    lbg = np.zeros(n_eq + 2 * n)
    ubg = np.concatenate([np.zeros(n_eq), np.full(2 * n, np.inf)])
    return lbg, ubg


def _pieces_to_z(pieces: list[tuple[float, float, float]], vt: VehicleType) -> np.ndarray:
    """(omega, v_bar, tau) pieces to the scaled decision vector, padded to N_PIECES."""
    pieces = [p for p in pieces if p[2] > 1e-9] or [(0.0, vt.v_max_mps, 1.0)]
    while len(pieces) < N_PIECES:
        om, vb, _ = pieces[-1]
        pieces.append((om, vb, 0.0))
    if len(pieces) > N_PIECES:
        raise ValueError(f"a warm start has {len(pieces)} pieces, more than {N_PIECES}")
    w, dv = vt.turn_rate_max_rps, vt.v_max_mps - vt.v_min_mps
    s = [tau / T_SCALE_S for _, _, tau in pieces]
    d = [float(np.clip(om / w, -1.0, 1.0)) * sk for (om, _, _), sk in zip(pieces, s, strict=True)]
    q = [np.clip((vb - vt.v_min_mps) / dv, 0.0, 1.0) for _, vb, _ in pieces]
    return np.array(d + q + s)


def _z_to_plan(z: np.ndarray, vt: VehicleType, t0_s: float) -> RatePlan:
    """Decision vector to a plan, with exactly the rates the NLP's model used."""
    n = N_PIECES
    w, dv = vt.turn_rate_max_rps, vt.v_max_mps - vt.v_min_mps
    d, q, s = z[:n], z[n : 2 * n], np.maximum(z[2 * n :], 0.0)
    tau = s * T_SCALE_S
    omega = d * w * T_SCALE_S / (tau + _TAU_EPS_S)
    return RatePlan(
        t0_s,
        tuple(float(o) for o in np.clip(omega, -w, w)),
        tuple(float(vt.v_min_mps + b * dv) for b in q),
        tuple(float(t) for t in tau),
    )


def _check_end(
    problem: int, end: State, center: tuple[float, float], radius: float, circ: int
) -> tuple[bool, str]:
    dx, dy = end.x_m - center[0], end.y_m - center[1]
    if problem == 3:
        dist = math.hypot(dx, dy)
        tangent = math.atan2(dy, dx) + circ * 0.5 * math.pi
        herr = abs(wrap_pi(end.theta_rad - tangent))
        good = abs(dist - radius) <= MISS_TOL_M and herr <= TANGENT_TOL_RAD
        return (
            good,
            f"radius error {dist - radius:.3g} m, heading error {math.degrees(herr):.3g} deg",
        )
    miss = math.hypot(dx, dy)
    return miss <= MISS_TOL_M, f"miss {miss:.3g} m"


def _solve_default_nlp(
    problem: int,
    state: State,
    center: tuple[float, float],
    vt: VehicleType,
    starts: list[np.ndarray],
    extra: float = 0.0,
    circ: int = 0,
    t0_s: float = 0.0,
    first_success: bool = False,
) -> tuple[RatePlan | None, float, str]:
    """Run the NLP from each start; return the best plan whose exact end state meets the
    terminal condition (or the first such, with ``first_success``), its objective, and a
    message. For the minimum-time problems a start that is itself feasible (the closed-form
    extremals are) stays a candidate, so polishing never returns a slower plan than it began
    from."""
    solver = _default_nlp(problem)
    lbx, ubx = _default_bounds()
    lbg, ubg = _constraint_bounds(problem)
    P = _params(state, center, vt, extra, circ)
    best: tuple[RatePlan | None, float, str] = (None, math.inf, "no start converged")
    for z0 in starts:
        if problem != 2:
            plan0 = _z_to_plan(z0, vt, t0_s)
            good0, _ = _check_end(problem, plan0.final_state(state, vt), center, extra, circ)
            f0 = plan0.duration_s / T_SCALE_S
            if good0 and f0 < best[1]:
                best = (plan0, f0, "start kept: the NLP found nothing faster")
        res = solver(x0=np.clip(z0, lbx, ubx), p=P, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        plan = _z_to_plan(np.asarray(res["x"]).ravel(), vt, t0_s)
        good, msg = _check_end(problem, plan.final_state(state, vt), center, extra, circ)
        if problem == 2 and abs(plan.duration_s - extra) > 1e-6:
            good = False
        if not good:
            if best[0] is None:
                best = (None, math.inf, f"{stats['return_status']}: {msg}")
            continue
        f = float(res["f"])
        if f < best[1]:
            best = (plan, f, stats["return_status"])
        if first_success:
            break
    return best


# --------------------------------------------------------------------------- closed form


def _turn_then_straight(
    x0, y0, th0, v0, tx, ty, alpha_v, w, v_bar, turn, tau1
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised: turn at full rate on side ``turn`` for tau1, then straight, speed command
    ``v_bar`` throughout, to pass exactly through (tx, ty). Newton on the turn time (the
    line-of-sight condition), then on the straight time. Returns (tau1, tau2, converged,
    final speed); tau1 is the initial guess on input."""
    tau1 = np.array(tau1, dtype=float)
    tmax = TWO_PI / w
    for _ in range(12):
        x1, y1, th1, _ = propagate_piece(x0, y0, th0, v0, turn * w, v_bar, tau1, alpha_v)
        dx, dy = tx - x1, ty - y1
        c, s = np.cos(th1), np.sin(th1)
        f = c * dy - s * dx
        along = c * dx + s * dy
        fp = -turn * w * np.where(np.abs(along) > 1.0, along, 1.0)
        step = np.clip(-f / fp, -0.5 / w, 0.5 / w)
        tau1 = np.clip(tau1 + step, 0.0, tmax)
        if np.all(np.abs(step) < 1e-12):
            break
    x1, y1, th1, v1 = propagate_piece(x0, y0, th0, v0, turn * w, v_bar, tau1, alpha_v)
    dx, dy = tx - x1, ty - y1
    c, s = np.cos(th1), np.sin(th1)
    lateral = c * dy - s * dx
    along = c * dx + s * dy
    dist = np.maximum(along, 0.0)
    tau2 = dist / v_bar
    for _ in range(8):
        e = np.exp(-alpha_v * tau2)
        d = v_bar * tau2 + (v1 - v_bar) * (1.0 - e) / alpha_v - dist
        step = d / (v_bar + (v1 - v_bar) * e)
        tau2 = np.maximum(tau2 - step, 0.0)
        if np.all(np.abs(step) < 1e-10):
            break
    converged = (np.abs(lateral) < 1e-4) & (along > 0.0)
    v_end = v_bar + (v1 - v_bar) * np.exp(-alpha_v * tau2)
    return tau1, tau2, converged, v_end


def _cs_turn_time(x0, y0, th0, tx, ty, radius, w, turn) -> np.ndarray:
    """Vectorised turn time of the geometric CS path (constant radius); NaN inside the circle."""
    cx = x0 - turn * radius * np.sin(th0)
    cy = y0 + turn * radius * np.cos(th0)
    dx, dy = tx - cx, ty - cy
    k = -turn * radius
    d2 = dx * dx + dy * dy - k * k
    length = np.sqrt(np.where(d2 > 0.0, d2, np.nan))
    phi = np.arctan2(dy, dx) - np.arctan2(k, length)
    return np.mod(turn * (phi - th0), TWO_PI) / w


def _pontryagin_ok(tau0, tau1, tau2, alpha_v, w, switch_margin_s) -> np.ndarray:
    """Pontryagin's conditions for the speed command of a slow-turn / fast-turn / straight
    extremal. With the final heading free and the last arc straight, the position costate is
    -(1/v_T) times the final direction and, in time-to-go u over the full-rate turn, the speed
    costate is e^{-alpha u} mu (L0/mu - I(u)) with I(u) = int_0^u e^{alpha s} cos(w s) ds and
    L0/mu = (e^{-alpha tau2} - 1)/alpha. v_bar = v_max needs it <= 0 over the fast turn
    (u in [0, tau1]) and v_bar = v_min needs it >= 0 over the slow turn (u in [tau1, tau1+tau0])."""
    ratio = (np.exp(-alpha_v * tau2) - 1.0) / alpha_v
    frac = np.linspace(0.0, 1.0, 40)
    u_fast = tau1[..., None] * frac
    u_slow = tau1[..., None] + tau0[..., None] * frac

    def integral(u):
        return (np.exp(alpha_v * u) * (alpha_v * np.cos(w * u) + w * np.sin(w * u)) - alpha_v) / (
            alpha_v * alpha_v + w * w
        )

    # The prefix length comes from a grid search, so the switch is only known to within a grid
    # step: the sign conditions are required away from the switch by one step either side.
    d_fast = integral(u_fast) - ratio[..., None]
    d_slow = integral(u_slow) - ratio[..., None]
    tol = 1e-9 + 1e-6 * np.abs(ratio)[..., None]
    margin = np.asarray(switch_margin_s)[..., None]
    fast_ok = np.all((d_fast >= -tol) | (u_fast >= tau1[..., None] - margin), axis=-1)
    slow_ok = np.all((d_slow <= tol) | (u_slow <= tau1[..., None] + margin), axis=-1)
    return fast_ok & slow_ok


@dataclass(frozen=True)
class ClosedForm:
    """Problem 1 by the closed-form extremal, for arrays of pairs: a full-rate turn on side
    ``turn`` with the speed command at v_min for ``tau0_s`` and at v_max for ``tau1_s``, then a
    straight at v_max for ``tau2_s``. ``valid`` marks pairs where it exists and satisfies
    Pontryagin's conditions; the others need the NLP."""

    time_s: np.ndarray
    tau0_s: np.ndarray
    tau1_s: np.ndarray
    tau2_s: np.ndarray
    turn: np.ndarray
    valid: np.ndarray

    def plan(self, index: int | tuple, vt: VehicleType, t0_s: float = 0.0) -> RatePlan:
        om = float(self.turn[index]) * vt.turn_rate_max_rps
        return RatePlan(
            t0_s,
            (om, om, 0.0),
            (vt.v_min_mps, vt.v_max_mps, vt.v_max_mps),
            (float(self.tau0_s[index]), float(self.tau1_s[index]), float(self.tau2_s[index])),
        )


def _prefixed_time(x0, y0, th0, v0, tx, ty, av, vmin, vmax, w, turn, tau0):
    """Total time of the slow-prefix extremal for given prefix durations (broadcast)."""
    x1, y1, th1, v1 = propagate_piece(x0, y0, th0, v0, turn * w, vmin, tau0, av)
    guess = _cs_turn_time(x1, y1, th1, tx, ty, vmax / w, w, turn)
    inside = np.isnan(guess)
    guess = np.where(inside, 0.0, guess)
    tau1, tau2, conv, _ = _turn_then_straight(x1, y1, th1, v1, tx, ty, av, w, vmax, turn, guess)
    total = np.where(conv & ~inside, tau0 + tau1 + tau2, np.inf)
    return total, tau1, tau2


def closed_form_min_time(x0, y0, th0, v0, tx, ty, vt: VehicleType, n_grid: int = 16) -> ClosedForm:
    """Problem 1 for many vehicle-target pairs at once (arrays broadcast together). Per turn
    side: the plain extremal (no slow prefix); where it fails Pontryagin's check, the best slow
    prefix on a grid, refined by a parabola."""
    x0, y0, th0, v0, tx, ty = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (x0, y0, th0, v0, tx, ty))
    )
    shape = x0.shape
    flat = [a.ravel() for a in (x0, y0, th0, v0, tx, ty)]
    av, vmin, vmax, w = vt.alpha_v, vt.v_min_mps, vt.v_max_mps, vt.turn_rate_max_rps
    n = flat[0].size
    best = {k: np.full(n, np.inf if k == "t" else 0.0) for k in ("t", "t0", "t1", "t2", "s")}
    valid = np.zeros(n, dtype=bool)
    for turn in (1.0, -1.0):
        zero = np.zeros(n)
        t_fin, tau1, tau2 = _prefixed_time(*flat, av, vmin, vmax, w, turn, zero)
        tau0 = zero
        ok = np.isfinite(t_fin) & _pontryagin_ok(zero, tau1, tau2, av, w, 0.0)
        redo = np.flatnonzero(~ok)
        if redo.size:
            sub = [a[redo] for a in flat]
            g_t, g_t0, g_t1, g_t2, g_ok = _best_prefix(sub, vt, turn, n_grid)
            t_fin, tau0, tau1, tau2 = (a.copy() for a in (t_fin, tau0, tau1, tau2))
            t_fin[redo], tau0[redo], tau1[redo], tau2[redo] = g_t, g_t0, g_t1, g_t2
            ok = ok.copy()
            ok[redo] = g_ok
        better = np.isfinite(t_fin) & (t_fin < best["t"])
        for key, val in (("t", t_fin), ("t0", tau0), ("t1", tau1), ("t2", tau2)):
            best[key] = np.where(better, val, best[key])
        best["s"] = np.where(better, turn, best["s"])
        valid = np.where(better, ok, valid)
    # The turn-then-straight family is only the whole story when the target lies outside both
    # turning circles: inside (or at the edge of) one, turning the short way needs two turns
    # (the CC family) or a tighter, slower turn, which the NLP explores instead.
    r = 1.05 * vmax / w
    for turn in (1.0, -1.0):
        cx = flat[0] - turn * (vmax / w) * np.sin(flat[2])
        cy = flat[1] + turn * (vmax / w) * np.cos(flat[2])
        valid &= np.hypot(flat[4] - cx, flat[5] - cy) >= r
    out = {k: v.reshape(shape) for k, v in best.items()}
    return ClosedForm(out["t"], out["t0"], out["t1"], out["t2"], out["s"], valid.reshape(shape))


def _best_prefix(flat, vt: VehicleType, turn: float, n_grid: int):
    """Grid search (and parabolic refinement) of the slow-prefix length for 1-D pair arrays."""
    x0, y0, th0, v0, tx, ty = flat
    av, vmin, vmax, w = vt.alpha_v, vt.v_min_mps, vt.v_max_mps, vt.turn_rate_max_rps
    ex = (..., None)
    # the prefix never needs to be longer than the whole turn at the tightest radius
    t_slow = _cs_turn_time(x0, y0, th0, tx, ty, vmin / w, w, turn)
    t_slow = np.where(np.isnan(t_slow), TWO_PI / w, t_slow)
    grid = t_slow[ex] * np.linspace(0.0, 1.0, n_grid)
    args = (x0[ex], y0[ex], th0[ex], v0[ex], tx[ex], ty[ex], av, vmin, vmax, w, turn)
    total, _, _ = _prefixed_time(*args, grid)
    k = np.argmin(total, axis=-1)
    h = t_slow / (n_grid - 1)
    km, kp = np.clip(k - 1, 0, n_grid - 1), np.clip(k + 1, 0, n_grid - 1)
    fm = np.take_along_axis(total, km[ex], -1)[..., 0]
    f0 = np.take_along_axis(total, k[ex], -1)[..., 0]
    fp = np.take_along_axis(total, kp[ex], -1)[..., 0]
    interior = (k > 0) & (k < n_grid - 1) & np.isfinite(fm) & np.isfinite(fp)
    with np.errstate(invalid="ignore", divide="ignore"):
        curv = fm - 2.0 * f0 + fp
        shift = np.where(interior & (curv > 0), 0.5 * (fm - fp) / curv, 0.0)
    tau0 = np.clip((k + np.clip(shift, -1.0, 1.0)) * h, 0.0, None)
    plain = (x0, y0, th0, v0, tx, ty, av, vmin, vmax, w, turn)
    t_ref, _, _ = _prefixed_time(*plain, tau0)
    tau0 = np.where(t_ref <= f0, tau0, k * h)  # keep the grid point unless refinement helped
    t_fin, tau1, tau2 = _prefixed_time(*plain, tau0)
    ok = np.isfinite(t_fin) & _pontryagin_ok(tau0, tau1, tau2, av, w, h)
    return t_fin, tau0, tau1, tau2, ok


# --------------------------------------------------------------------------- warm starts


def _problem1_starts(state: State, target: tuple[float, float], vt: VehicleType) -> list:
    """Starts for the NLP: the closed-form extremal of each side where it exists (feasible by
    construction); for a target within two turning diameters, also turn-away-then-back
    starts (the CC family of Dubins paths)."""
    w, vmin, vmax = vt.turn_rate_max_rps, vt.v_min_mps, vt.v_max_mps
    dist = math.hypot(target[0] - state.x_m, target[1] - state.y_m)
    starts = []
    for turn in (1.0, -1.0):
        cf = _one_side(state, target, vt, turn)
        if cf is not None:
            starts.append(_pieces_to_z(cf, vt))
        if cf is None or dist < 4.0 * vmax / w:
            t_arc = math.pi / w
            starts.append(
                _pieces_to_z(
                    [
                        (-turn * w, vmin, 0.3 * t_arc),
                        (turn * w, vmin, t_arc),
                        (0.0, vmax, dist / vmax + 1.0),
                    ],
                    vt,
                )
            )
    return starts


def _one_side(state: State, target: tuple[float, float], vt: VehicleType, turn: float):
    w, vmin, vmax = vt.turn_rate_max_rps, vt.v_min_mps, vt.v_max_mps
    args = (
        state.x_m,
        state.y_m,
        state.theta_rad,
        state.speed_mps,
        target[0],
        target[1],
        vt.alpha_v,
        vmin,
        vmax,
        w,
        turn,
    )
    grid = np.linspace(0.0, TWO_PI / w, 24)
    total, tau1, tau2 = _prefixed_time(*args, grid)
    k = int(np.argmin(total))
    if not np.isfinite(total[k]):
        return None
    return [(turn * w, vmin, grid[k]), (turn * w, vmax, tau1[k]), (0.0, vmax, tau2[k])]


def _problem3_start(
    state: State, center: tuple[float, float], radius: float, circ: int, vt: VehicleType
) -> list:
    w, vmax = vt.turn_rate_max_rps, vt.v_max_mps
    r = vmax / w
    starts = []
    for turn in (1, -1):
        path = cs_to_circle(
            state.x_m, state.y_m, state.theta_rad, r, turn, center[0], center[1], radius, circ
        )
        if path is None:
            continue
        t_arc = path.segments[0][2] / r / w
        starts.append(
            _pieces_to_z([(turn * w, vmax, t_arc), (0.0, vmax, path.segments[1][2] / vmax)], vt)
        )
    if not starts:  # inside the circle: head out radially first
        starts.append(_pieces_to_z([(w, vmax, math.pi / w), (0.0, vmax, radius / vmax)], vt))
    return starts


def _problem2_starts(
    state: State, target: tuple[float, float], vt: VehicleType, T: float, p1: RatePlan
) -> list[np.ndarray]:
    """Starts for the fixed-time problem, tried in order (measured on 80 random cases at 1.05,
    1.1, 1.3 and 1.6 times the minimum time: the first solved 70-97 %, all four together every
    case): the constant-speed path that takes T, the minimum-time plan stretched to T, the
    same at v_min, and an S-turn detour."""
    w, vmin = vt.turn_rate_max_rps, vt.v_min_mps
    stretched = _shift_plan(p1, p1.t0_s, T)
    first_turn = next((om for om in p1.omega_rps if abs(om) > 1e-9), w)
    turn = 1.0 if first_turn > 0 else -1.0
    extra = max(T - p1.duration_s, 1.0)
    turning = sum(
        tau
        for om, _, tau in zip(p1.omega_rps, p1.v_bar_mps, p1.tau_s, strict=True)
        if abs(om) > 1e-9
    )
    straight = max(p1.duration_s - turning, 0.0)
    return [
        _slow_start(state, target, vt, T, p1),
        _pieces_to_z(stretched, vt),
        _pieces_to_z([(om, vmin, tau) for om, _, tau in stretched], vt),
        _pieces_to_z(
            [
                (-0.5 * turn * w, vmin, 0.5 * extra),
                (turn * w, vmin, 0.5 * extra + turning),
                (0.0, vmin, straight),
            ],
            vt,
        ),
    ]


def _slow_start(
    state: State, target: tuple[float, float], vt: VehicleType, T: float, p1: RatePlan
) -> np.ndarray:
    """A feasible-looking start for the fixed-time problem: the turn-then-straight path at the
    constant speed command that takes T; if even v_min is too fast, first orbit at full rate."""
    w, vmin, vmax = vt.turn_rate_max_rps, vt.v_min_mps, vt.v_max_mps
    first_turn = next((om for om in p1.omega_rps if abs(om) > 1e-9), 1.0)
    turn = 1.0 if first_turn > 0 else -1.0
    speeds = np.linspace(vmin, vmax, 28)

    def ts_times(st: State, speeds=speeds) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        guess = _cs_turn_time(
            st.x_m, st.y_m, st.theta_rad, target[0], target[1], speeds / w, w, turn
        )
        guess = np.where(np.isnan(guess), 0.5 * np.pi / w, guess)
        t1, t2, conv, _ = _turn_then_straight(
            st.x_m,
            st.y_m,
            st.theta_rad,
            st.speed_mps,
            target[0],
            target[1],
            vt.alpha_v,
            w,
            speeds,
            turn,
            guess,
        )
        return np.where(conv, t1 + t2, np.nan), t1, t2

    total, _, _ = ts_times(state)
    if np.all(np.isnan(total)):
        return _pieces_to_z(list(zip(p1.omega_rps, p1.v_bar_mps, p1.tau_s, strict=True)), vt)
    if np.nanmax(total) >= T:  # slowing down alone is enough: the speed that takes T
        good = np.isfinite(total)
        order = np.argsort(total[good])
        v_star = float(np.interp(T, total[good][order], speeds[good][order]))
        _, a1, a2 = ts_times(state, np.array([v_star]))
        return _pieces_to_z([(turn * w, v_star, float(a1[0])), (0.0, v_star, float(a2[0]))], vt)
    # orbit first: fixed point on the orbit time
    loop = 0.0
    for _ in range(8):
        x, y, th, v = propagate_piece(
            state.x_m,
            state.y_m,
            state.theta_rad,
            state.speed_mps,
            turn * w,
            vmin,
            loop,
            vt.alpha_v,
        )
        tot, a1, a2 = ts_times(State(float(x), float(y), float(th), float(v)))
        if np.isnan(tot[0]):
            break
        loop = max(0.0, loop + (T - loop - tot[0]))
    return _pieces_to_z(
        [(turn * w, vmin, loop), (turn * w, vmin, float(a1[0])), (0.0, vmin, float(a2[0]))], vt
    )


# --------------------------------------------------------------------------- paper NLP


@functools.cache
def _paper_nlp(problem: int, n_p: int, p: int) -> ca.Function:
    tb = ca.SX.sym("tb", n_p)  # heading command relative to theta0 (rad)
    q = ca.SX.sym("q", n_p)  # scaled speed command
    P = ca.SX.sym("P", N_PARAMS)
    x, y, th, v = P[0], P[1], P[2], P[3]
    at, av, vmin, vmax, w = P[4], P[5], P[6], P[7], P[8]
    if problem == 2:
        T = P[9]
        decision = ca.vertcat(tb, q)
    else:
        Ts = ca.SX.sym("T")
        T = Ts * T_SCALE_S
        decision = ca.vertcat(tb, q, Ts)
    dt = T / (n_p * p)
    g_rate = []
    energy = 0
    for j in range(n_p):
        theta_bar = P[2] + tb[j]
        vb = vmin + q[j] * (vmax - vmin)
        g_rate.append(at * (theta_bar - th) / w)
        for _ in range(p):
            # exact lags at 0, dt/2, dt; Simpson's rule for the position and energy
            samples = []
            for frac in (0.0, 0.5, 1.0):
                e_t = ca.exp(-at * frac * dt)
                e_v = ca.exp(-av * frac * dt)
                th_s = theta_bar + (th - theta_bar) * e_t
                v_s = vb + (v - vb) * e_v
                rate = at * (theta_bar - th) * e_t
                samples.append((th_s, v_s, rate))
            wts = (1.0, 4.0, 1.0)
            x = x + dt / 6 * sum(c * s[1] * ca.cos(s[0]) for c, s in zip(wts, samples, strict=True))
            y = y + dt / 6 * sum(c * s[1] * ca.sin(s[0]) for c, s in zip(wts, samples, strict=True))
            energy += (
                dt
                / 6
                * sum(
                    c * ((s[2] / w) ** 2 + ((s[1] - vmin) / (vmax - vmin)) ** 2)
                    for c, s in zip(wts, samples, strict=True)
                )
            )
            th, v = samples[2][0], samples[2][1]
    g = _terminal_residuals(problem, x, y, th, P) + g_rate
    f = energy / T_SCALE_S if problem == 2 else Ts
    nlp = {"x": decision, "p": P, "f": f, "g": ca.vertcat(*g)}
    return ca.nlpsol(f"paper_p{problem}_{n_p}_{p}", "ipopt", nlp, _IPOPT_OPTS)


def _solve_paper(
    problem: int,
    state: State,
    center: tuple[float, float],
    vt: VehicleType,
    n_p: int,
    p: int,
    extra: float,
    circ: int,
    t0_s: float,
    initial_dt_s: float,
) -> tuple[CommandPlan | None, str]:
    solver = _paper_nlp(problem, n_p, p)
    P = _params(state, center, vt, extra, circ)
    lbx = [-math.pi] * n_p + [0.0] * n_p
    ubx = [math.pi] * n_p + [1.0] * n_p
    x0 = [0.0] * n_p + [1.0] * n_p  # Table IV: sigma = [0.148 km/s, 0 deg]
    if problem != 2:
        lbx.append(1e-3)
        ubx.append(200.0)
        x0.append(initial_dt_s * n_p * p / T_SCALE_S)
    ng = 2 + n_p
    lbg = [0.0, 0.0] + [-1.0] * n_p
    ubg = [0.0, 0.0] + [1.0] * n_p
    res = solver(x0=x0, p=P, lbx=lbx, ubx=ubx, lbg=lbg[:ng], ubg=ubg[:ng])
    status = solver.stats()["return_status"]
    if not solver.stats()["success"]:
        return None, status
    z = np.asarray(res["x"]).ravel()
    T = extra if problem == 2 else float(z[-1]) * T_SCALE_S
    dv = vt.v_max_mps - vt.v_min_mps
    plan = CommandPlan(
        t0_s,
        tuple(float(state.theta_rad + a) for a in z[:n_p]),
        tuple(float(vt.v_min_mps + b * dv) for b in z[n_p : 2 * n_p]),
        T / n_p,
    )
    return plan, status


# --------------------------------------------------------------------------- public API


def _check_formulation(formulation: str) -> None:
    if formulation not in FORMULATIONS:
        raise ValueError(f"unknown formulation {formulation!r}; choose from {FORMULATIONS}")


def solve_problem1(
    state: State,
    target: tuple[float, float],
    vt: VehicleType,
    formulation: str = "default",
    *,
    n_p: int = 5,
    p: int = 10,
    t0_s: float = 0.0,
    use_closed_form: bool = True,
    initial_dt_s: float = 0.3,
) -> Solution:
    """Minimum time for one vehicle to reach ``target`` (x_m, y_m)."""
    _check_formulation(formulation)
    start = time.perf_counter()
    if formulation == "paper":
        plan, msg = _solve_paper(1, state, target, vt, n_p, p, 0.0, 0, t0_s, initial_dt_s)
        wall = time.perf_counter() - start
        if plan is None:
            return Solution(1, "failed", formulation, None, None, wall_s=wall, message=msg)
        return Solution(
            1, "optimal", formulation, plan.duration_s, plan, method="nlp", wall_s=wall, message=msg
        )
    if use_closed_form:
        cf = closed_form_min_time(
            state.x_m, state.y_m, state.theta_rad, state.speed_mps, target[0], target[1], vt
        )
        if bool(cf.valid):
            plan = cf.plan((), vt, t0_s)
            return Solution(
                1,
                "optimal",
                formulation,
                float(cf.time_s),
                plan,
                method="closed-form",
                wall_s=time.perf_counter() - start,
            )
    plan, _f, msg = _solve_default_nlp(
        1, state, target, vt, _problem1_starts(state, target, vt), t0_s=t0_s
    )
    wall = time.perf_counter() - start
    if plan is None:
        return Solution(1, "failed", formulation, None, None, wall_s=wall, message=msg)
    return Solution(
        1, "optimal", formulation, plan.duration_s, plan, method="nlp", wall_s=wall, message=msg
    )


def solve_problem2(
    state: State,
    target: tuple[float, float],
    vt: VehicleType,
    time_s: float,
    formulation: str = "default",
    *,
    n_p: int = 5,
    p: int = 10,
    t0_s: float = 0.0,
    warm: RatePlan | None = None,
    min_time: Solution | None = None,
) -> Solution:
    """Minimum energy for one vehicle to reach ``target`` exactly ``time_s`` after ``t0_s``.

    Infeasible when ``time_s`` is below the vehicle's minimum time (Problem 1). ``warm`` is a
    previous plan (e.g. the last replan), tried first; ``min_time`` a known Problem 1 answer."""
    _check_formulation(formulation)
    start = time.perf_counter()
    if not (math.isfinite(time_s) and time_s > 0.0):
        return Solution(2, "infeasible", formulation, None, None, message="time_s must be > 0")
    plan, msg = None, ""
    if formulation == "paper":
        plan, msg = _solve_paper(2, state, target, vt, n_p, p, time_s, 0, t0_s, 0.3)
    elif warm is not None:
        start_z = [_pieces_to_z(_shift_plan(warm, t0_s, time_s), vt)]
        plan, _, msg = _solve_default_nlp(2, state, target, vt, start_z, time_s, t0_s=t0_s)
    if plan is None:
        # Either T is below the minimum time (the answer is 'infeasible', by the paper's
        # theorem) or the starts built from the minimum-time plan are needed.
        if min_time is None:
            min_time = solve_problem1(state, target, vt, t0_s=t0_s)
        if min_time.ok and time_s < min_time.time_s - 1e-6:
            return Solution(
                2, "infeasible", formulation, None, None, wall_s=time.perf_counter() - start,
                message=f"time_s below the minimum time {min_time.time_s:.3f} s",
            )  # fmt: skip
        if formulation == "default" and min_time.ok:
            starts = _problem2_starts(state, target, vt, time_s, min_time.plan)
            plan, _, msg = _solve_default_nlp(
                2, state, target, vt, starts, time_s, t0_s=t0_s, first_success=True
            )
        elif not min_time.ok:
            msg = "minimum time unknown: " + min_time.message
    wall = time.perf_counter() - start
    if plan is None:
        return Solution(2, "failed", formulation, None, None, wall_s=wall, message=msg)
    return Solution(
        2,
        "optimal",
        formulation,
        time_s,
        plan,
        energy=plan_energy(plan, state, vt),
        method="nlp",
        wall_s=wall,
        message=msg,
    )


def solve_problem3(
    state: State,
    center: tuple[float, float],
    radius_m: float,
    vt: VehicleType,
    circulation: int = 0,
    formulation: str = "default",
    *,
    n_p: int = 5,
    p: int = 10,
    t0_s: float = 0.0,
) -> Solution:
    """Minimum time to reach the circle (``center``, ``radius_m``) tangentially, circulating
    counter-clockwise (+1), clockwise (-1) or whichever is faster (0)."""
    _check_formulation(formulation)
    if circulation not in (-1, 0, 1):
        raise ValueError("circulation must be -1, 0 or +1")
    if not radius_m > 0.0:
        raise ValueError("radius_m must be > 0")
    start = time.perf_counter()
    best: Solution | None = None
    msg = ""
    for circ in (1, -1) if circulation == 0 else (circulation,):
        if formulation == "paper":
            plan, msg = _solve_paper(3, state, center, vt, n_p, p, radius_m, circ, t0_s, 0.3)
        else:
            starts = _problem3_start(state, center, radius_m, circ, vt)
            plan, _, msg = _solve_default_nlp(3, state, center, vt, starts, radius_m, circ, t0_s)
        if plan is not None and (best is None or plan.duration_s < best.time_s):
            best = Solution(
                3,
                "optimal",
                formulation,
                plan.duration_s,
                plan,
                method="nlp",
                message=msg,
                circulation=circ,
            )
    wall = time.perf_counter() - start
    if best is None:
        return Solution(3, "failed", formulation, None, None, wall_s=wall, message=msg)
    return Solution(
        3,
        best.status,
        formulation,
        best.time_s,
        best.plan,
        method=best.method,
        wall_s=wall,
        message=best.message,
        circulation=best.circulation,
    )


def plan_energy(plan: RatePlan | CommandPlan, state: State, vt: VehicleType) -> float | None:
    """The energy of a default-formulation plan (exact), None for a paper plan."""
    if not isinstance(plan, RatePlan):
        return None
    total, v = 0.0, state.speed_mps
    for omega, vb, tau in zip(plan.omega_rps, plan.v_bar_mps, plan.tau_s, strict=True):
        total += float(
            piece_energy(
                v, omega, vb, tau, vt.alpha_v, vt.v_min_mps, vt.v_max_mps, vt.turn_rate_max_rps
            )
        )
        v = vb + (v - vb) * math.exp(-vt.alpha_v * tau)
    return total


def _shift_plan(plan: RatePlan, t_s: float, remaining_s: float) -> list[tuple[float, float, float]]:
    """The part of ``plan`` still to fly at ``t_s``, stretched to ``remaining_s``."""
    rest = plan.after(t_s)
    pieces = list(zip(rest.omega_rps, rest.v_bar_mps, rest.tau_s, strict=True))
    if not pieces:
        pieces = [(0.0, plan.v_bar_mps[-1], remaining_s)]
    total = sum(p[2] for p in pieces)
    if total > 0:
        pieces = [(om, vb, tau * remaining_s / total) for om, vb, tau in pieces]
    return pieces


__all__ = [
    "FORMULATIONS",
    "N_PIECES",
    "Solution",
    "closed_form_min_time",
    "plan_energy",
    "solve_problem1",
    "solve_problem2",
    "solve_problem3",
]
