"""The full-rate-turn-then-straight extremals of model (1), shared by Problems 1 and 3.

Far from its goal, the minimum-time control of model (1) under (2)-(3) turns at the full rate,
then flies straight, with the speed command at v_max (the slow turn first, at v_min, when that
pays). With those fixed, the problem is two equations in the turn time and the straight time,
solved here by a vectorised Newton iteration for arrays of vehicle-goal pairs at once. The goal
is a line condition at the end of the turn:

* a point (Problem 1): the straight passes through (tx, ty) (``radius`` 0, ``circ`` +1);
* a circle (Problem 3): the straight is tangent to the circle of ``radius`` around (tx, ty),
  circulating ``circ`` (+1 counter-clockwise, -1 clockwise); the path ends at the tangent point.

With the final heading free, the final arc straight and the final speed free, the costates are
those of Problem 1 in both cases (position costate -(1/v_T) along the final direction, speed
costate 0 at the end), so one Pontryagin check of the speed command (:func:`pontryagin_ok`)
serves both problems.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planners.model import TWO_PI, RatePlan, VehicleType, lag_response, propagate_piece
from planners.nlp import CASADI_OPS

# The closed form's arithmetic (:func:`prefixed_time` and :func:`pontryagin_ok`, so the whole
# of :func:`extremal_min_time`'s turn-then-straight iterations and Pontryagin checks) in
# compiled functions mapped over the entries (built at warm-up: :func:`warm_up`; CasADi's
# virtual machine without a C compiler). False: numpy throughout, the reference the compiled
# functions are measured against (the same iterations; numpy stops a loop once every entry
# has converged, the compiled functions run each to its full count).
COMPILED_CLOSED_FORM = True
_MAP_SIZES = (8, 16, 32, 64, 128, 256, 512)  # the mapped functions' entry counts: a call
# takes the smallest that holds the entries left if it pads them by at most half, else the
# largest that they fill (each call costs about 10 us of Python, an entry about 1 us of C)
_PONTRYAGIN_POINTS = 40  # the checks' points along each turn


def turn_then_straight(
    x0, y0, th0, v0, tx, ty, alpha_v, w, v_bar, turn, tau1, radius=0.0, circ=1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised: turn at full rate on side ``turn`` for tau1, then straight, speed command
    ``v_bar`` throughout, to the goal (a point, or a circle's tangent point). Newton on the turn
    time (the line condition), then on the straight time. Returns (tau1, tau2, converged,
    final speed); tau1 is the initial guess on input."""
    tau1 = np.array(tau1, dtype=float)
    tmax = TWO_PI / w
    for _ in range(12):
        x1, y1, th1, _ = propagate_piece(x0, y0, th0, v0, turn * w, v_bar, tau1, alpha_v)
        dx, dy = tx - x1, ty - y1
        c, s = np.cos(th1), np.sin(th1)
        f = circ * (c * dy - s * dx) - radius
        along = c * dx + s * dy
        fp = -circ * turn * w * np.where(np.abs(along) > 1.0, along, 1.0)
        step = np.clip(-f / fp, -0.5 / w, 0.5 / w)
        tau1 = np.clip(tau1 + step, 0.0, tmax)
        if np.all(np.abs(step) < 1e-12):
            break
    x1, y1, th1, v1 = propagate_piece(x0, y0, th0, v0, turn * w, v_bar, tau1, alpha_v)
    dx, dy = tx - x1, ty - y1
    c, s = np.cos(th1), np.sin(th1)
    lateral = circ * (c * dy - s * dx) - radius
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
    v_end = lag_response(v1, v_bar, alpha_v, tau2)
    return tau1, tau2, converged, v_end


def cs_turn_time(x0, y0, th0, tx, ty, radius, w, turn, goal_radius=0.0, circ=1.0) -> np.ndarray:
    """Vectorised turn time of the geometric CS path (constant turn radius ``radius``) to the
    goal; NaN where none exists (a point inside the turning circle)."""
    cx = x0 - turn * radius * np.sin(th0)
    cy = y0 + turn * radius * np.cos(th0)
    dx, dy = tx - cx, ty - cy
    # the goal lies at left-distance circ*R of the straight, the turn centre at turn*radius
    k = circ * goal_radius - turn * radius
    d2 = dx * dx + dy * dy - k * k
    length = np.sqrt(np.where(d2 > 0.0, d2, np.nan))
    phi = np.arctan2(dy, dx) - np.arctan2(k, length)
    return np.mod(turn * (phi - th0), TWO_PI) / w


def pontryagin_ok(tau0, tau1, tau2, alpha_v, w, switch_margin_s) -> np.ndarray:
    """Pontryagin's conditions for the speed command of a slow-turn / fast-turn / straight
    extremal. With the final heading free and the last arc straight, the position costate is
    -(1/v_T) times the final direction and, in time-to-go u over the full-rate turn, the speed
    costate is e^{-alpha u} mu (L0/mu - I(u)) with I(u) = int_0^u e^{alpha s} cos(w s) ds and
    L0/mu = (e^{-alpha tau2} - 1)/alpha. v_bar = v_max needs it <= 0 over the fast turn
    (u in [0, tau1]) and v_bar = v_min needs it >= 0 over the slow turn (u in [tau1, tau1+tau0])."""
    if COMPILED_CLOSED_FORM:
        (ok,) = _mapped(_pontryagin_function, (alpha_v, w), (tau0, tau1, tau2, switch_margin_s))
        return ok > 0.5
    ratio = (np.exp(-alpha_v * tau2) - 1.0) / alpha_v
    frac = np.linspace(0.0, 1.0, _PONTRYAGIN_POINTS)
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
    """A minimum-time extremal for arrays of pairs: a full-rate turn on side ``turn`` with the
    speed command at v_min for ``tau0_s`` and at v_max for ``tau1_s``, then a straight at v_max
    for ``tau2_s``. ``valid`` marks pairs where it exists, satisfies Pontryagin's conditions and
    lies in the region where the family is the whole story; the others need the NLP.
    ``circulation`` is the circle's direction (Problem 3; +1 for a point)."""

    time_s: np.ndarray
    tau0_s: np.ndarray
    tau1_s: np.ndarray
    tau2_s: np.ndarray
    turn: np.ndarray
    valid: np.ndarray
    circulation: np.ndarray | None = None

    def plan(self, index: int | tuple, vt: VehicleType, t0_s: float = 0.0) -> RatePlan:
        om = float(self.turn[index]) * vt.turn_rate_max_rps
        return RatePlan(
            t0_s,
            (om, om, 0.0),
            (vt.v_min_mps, vt.v_max_mps, vt.v_max_mps),
            (float(self.tau0_s[index]), float(self.tau1_s[index]), float(self.tau2_s[index])),
        )


def prefixed_time(x0, y0, th0, v0, tx, ty, av, vmin, vmax, w, turn, tau0, radius=0.0, circ=1.0):
    """Total time of the slow-prefix extremal for given prefix durations (broadcast):
    (total, inf where it does not exist; tau1; tau2)."""
    if COMPILED_CLOSED_FORM:
        total, tau1, tau2 = _mapped(
            _prefixed_function,
            (av, vmin, vmax, w),
            (x0, y0, th0, v0, tx, ty, turn, tau0, radius, circ),
        )
        return total, tau1, tau2
    x1, y1, th1, v1 = propagate_piece(x0, y0, th0, v0, turn * w, vmin, tau0, av)
    guess = cs_turn_time(x1, y1, th1, tx, ty, vmax / w, w, turn, radius, circ)
    inside = np.isnan(guess)
    guess = np.where(inside, 0.0, guess)
    tau1, tau2, conv, _ = turn_then_straight(
        x1, y1, th1, v1, tx, ty, av, w, vmax, turn, guess, radius, circ
    )
    total = np.where(conv & ~inside, tau0 + tau1 + tau2, np.inf)
    return total, tau1, tau2


def prefix_gain_bound_s(vt: VehicleType) -> float:
    """An upper bound on the time a slow prefix can save over the plain extremal on the same
    side, for goals clear of both turning circles (by twice the radius at v_max): the heading
    changes at the same full rate either way, the tighter turn only moves the straight's
    start (by at most twice the difference of the turning radii), so four times that
    difference flown at v_min is generous (measured on 1,200 random pairs 150 m to 40 km
    away: at most 0.53 s; this bound is 2.6 s for the paper's types)."""
    w = vt.turn_rate_max_rps
    return 4.0 * (vt.v_max_mps - vt.v_min_mps) / w / vt.v_min_mps


def _both_sides(arrays):
    """Each array twice over, for a left (+1) then a right (-1) turn: (arrays, turn)."""
    n = arrays[0].size
    return [np.concatenate([a, a]) for a in arrays], np.repeat([1.0, -1.0], n)


def _pick_side(n: int, t_fin, valid, *rest):
    """Per pair, the faster of its two sides (the left on a tie, as the loop over sides did)."""
    better = np.isfinite(t_fin[n:]) & (t_fin[n:] < t_fin[:n])
    both_inf = ~np.isfinite(t_fin[:n]) & ~np.isfinite(t_fin[n:])
    pick = [np.where(better, a[n:], a[:n]) for a in (t_fin, valid, *rest)]
    pick[1] = pick[1] & ~both_inf
    return pick[:2] + [np.where(both_inf, 0.0, a) for a in pick[2:]]


def extremal_min_time(
    x0, y0, th0, v0, tx, ty, vt: VehicleType, radius=0.0, circ=1.0, n_grid: int = 16
) -> ClosedForm:
    """The best extremal over both turn sides for arrays of pairs (broadcast together; both
    sides in one vectorised pass). Per side: the plain extremal (no slow prefix); where it
    fails Pontryagin's check and could still win, the best slow prefix on a grid, refined by a
    parabola. ``valid``
    here is existence and Pontryagin only; the callers add the region where the family is the
    whole story."""
    x0, y0, th0, v0, tx, ty, radius, circ = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (x0, y0, th0, v0, tx, ty, radius, circ))
    )
    shape = x0.shape
    n = x0.size
    flat, turn = _both_sides([a.ravel() for a in (x0, y0, th0, v0, tx, ty, radius, circ)])
    goal = flat[6:]
    flat = flat[:6]
    av, vmin, vmax, w = vt.alpha_v, vt.v_min_mps, vt.v_max_mps, vt.turn_rate_max_rps
    tau0 = np.zeros(2 * n)
    t_fin, tau1, tau2 = prefixed_time(*flat, av, vmin, vmax, w, turn, tau0, *goal)
    ok = np.isfinite(t_fin) & pontryagin_ok(tau0, tau1, tau2, av, w, 0.0)
    # a side slower than the other side's settled time by more than a slow prefix can ever
    # gain cannot win and needs no prefix search (only clear of the turning circles: nearer,
    # the tighter turn can gain much more)
    settled = np.where(ok, t_fin, np.inf)
    hopeless = t_fin >= np.concatenate([settled[n:], settled[:n]]) + prefix_gain_bound_s(vt)
    r_max = vmax / w
    hopeless &= turning_centres_clear(*flat[:3], *flat[4:6], vt, goal[0] + 2.0 * r_max)
    redo = np.flatnonzero(~ok & ~hopeless)
    if redo.size:
        sub = [a[redo] for a in flat]
        g_t, g_t0, g_t1, g_t2, g_ok = _best_prefix(
            sub, vt, turn[redo], n_grid, goal[0][redo], goal[1][redo]
        )
        t_fin[redo], tau0[redo], tau1[redo], tau2[redo] = g_t, g_t0, g_t1, g_t2
        ok[redo] = g_ok
    t_fin = np.where(np.isfinite(t_fin), t_fin, np.inf)
    t, valid, t0, t1, t2, side = _pick_side(n, t_fin, ok, tau0, tau1, tau2, turn)
    out = [a.reshape(shape) for a in (t, t0, t1, t2, side)]
    return ClosedForm(*out, (valid & np.isfinite(t)).reshape(shape), circ)


def plain_extremal(x0, y0, th0, v0, tx, ty, vt: VehicleType, radius=0.0, circ=1.0) -> ClosedForm:
    """The extremal without a slow prefix (full-rate turn and straight, both at v_max), the
    better turn side, for arrays (broadcast together): both sides in one vectorised Newton, no
    grid. ``valid`` is existence and Pontryagin's check (the prefix would not pay)."""
    x0, y0, th0, v0, tx, ty, radius, circ = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (x0, y0, th0, v0, tx, ty, radius, circ))
    )
    shape = x0.shape
    n = x0.size
    flat, turn = _both_sides([a.ravel() for a in (x0, y0, th0, v0, tx, ty, radius, circ)])
    av, vmax, w = vt.alpha_v, vt.v_max_mps, vt.turn_rate_max_rps
    zero = np.zeros(2 * n)
    # prefixed_time without a prefix, compiled (Problem 3's calls are a handful of entries,
    # where numpy's calls per iteration cost 10 times the arithmetic)
    x0f, y0f, th0f, v0f, txf, tyf, rf, cf = flat
    tau1, tau2, conv, inside = turn_then_straight_compiled(
        x0f, y0f, th0f, v0f, txf, tyf, vmax, turn, rf, cf, av, w, 0.0
    )
    t_fin = np.where(conv & ~inside, tau1 + tau2, np.inf)
    ok = pontryagin_ok(zero, tau1, tau2, av, w, 0.0)
    t, valid, t1, t2, side = _pick_side(n, t_fin, ok, tau1, tau2, turn)
    z = np.zeros(shape)
    out = [a.reshape(shape) for a in (t, t1, t2, side)]
    return ClosedForm(
        out[0], z, out[1], out[2], out[3], (valid & np.isfinite(t)).reshape(shape), circ
    )


def turning_centres_clear(x0, y0, th0, tx, ty, vt: VehicleType, clearance_m) -> np.ndarray:
    """True where (tx, ty) is at least ``clearance_m`` from the centres of both full-rate turns
    at v_max (the region where the turn-then-straight family is the whole story)."""
    r = vt.v_max_mps / vt.turn_rate_max_rps
    ok = np.ones(np.broadcast(x0, tx).shape, dtype=bool)
    for turn in (1.0, -1.0):
        cx = x0 - turn * r * np.sin(th0)
        cy = y0 + turn * r * np.cos(th0)
        ok &= np.hypot(tx - cx, ty - cy) >= clearance_m
    return ok


def _best_prefix(flat, vt: VehicleType, turn, n_grid: int, radius, circ):
    """Grid search (and parabolic refinement) of the slow-prefix length for 1-D pair arrays."""
    grid = _prefix_grid(flat, vt, turn, n_grid, radius, circ)
    return _refine_prefix(flat, vt, turn, radius, circ, *grid)


def _prefix_grid(flat, vt: VehicleType, turn, n_grid: int, radius, circ):
    """The slow-prefix extremal on a grid of prefix lengths from 0 (the plain extremal) to the
    whole turn at the tightest radius: (t_slow, grid, total, tau1, tau2), the last four with
    the grid along the last axis."""
    x0, y0, th0, v0, tx, ty = flat
    av, vmin, vmax, w = vt.alpha_v, vt.v_min_mps, vt.v_max_mps, vt.turn_rate_max_rps
    ex = (..., None)
    # the prefix never needs to be longer than the whole turn at the tightest radius
    turn = np.asarray(turn, dtype=float)
    t_slow = cs_turn_time(x0, y0, th0, tx, ty, vmin / w, w, turn, radius, circ)
    t_slow = np.where(np.isnan(t_slow), TWO_PI / w, t_slow)
    grid = t_slow[ex] * np.linspace(0.0, 1.0, n_grid)
    args = (x0[ex], y0[ex], th0[ex], v0[ex], tx[ex], ty[ex], av, vmin, vmax, w, turn[ex])
    total, tau1, tau2 = prefixed_time(*args, grid, radius[ex], circ[ex])
    return t_slow, grid, total, tau1, tau2


def _refine_prefix(flat, vt: VehicleType, turn, radius, circ, t_slow, grid, total, g1, g2):
    """The best grid point, refined by a parabola through it and its neighbours (kept only
    where that is faster), and Pontryagin's check of the result."""
    x0, y0, th0, v0, tx, ty = flat
    av, vmin, vmax, w = vt.alpha_v, vt.v_min_mps, vt.v_max_mps, vt.turn_rate_max_rps
    ex = (..., None)
    n_grid = grid.shape[-1]
    k = np.argmin(total, axis=-1)
    h = t_slow / (n_grid - 1)
    km, kp = np.clip(k - 1, 0, n_grid - 1), np.clip(k + 1, 0, n_grid - 1)

    def at(a, idx):
        return np.take_along_axis(a, idx[ex], -1)[..., 0]

    fm, f0, fp = at(total, km), at(total, k), at(total, kp)
    interior = (k > 0) & (k < n_grid - 1) & np.isfinite(fm) & np.isfinite(fp)
    with np.errstate(invalid="ignore", divide="ignore"):
        curv = fm - 2.0 * f0 + fp
        shift = np.where(interior & (curv > 0), 0.5 * (fm - fp) / curv, 0.0)
    tau0 = np.clip((k + np.clip(shift, -1.0, 1.0)) * h, 0.0, None)
    plain = (x0, y0, th0, v0, tx, ty, av, vmin, vmax, w, np.asarray(turn, dtype=float))
    t_ref, r1, r2 = prefixed_time(*plain, tau0, radius, circ)
    use = t_ref <= f0  # keep the grid point unless refinement helped
    tau0 = np.where(use, tau0, at(grid, k))
    t_fin = np.where(use, t_ref, f0)
    tau1 = np.where(use, r1, at(g1, k))
    tau2 = np.where(use, r2, at(g2, k))
    ok = np.isfinite(t_fin) & pontryagin_ok(tau0, tau1, tau2, av, w, h)
    return t_fin, tau0, tau1, tau2, ok


SLOW_DOWN_SPEEDS = 28  # the speed grid of the slow-down family (Problem 2's start)
_TTS_ITERS = (12, 8)  # turn_then_straight's iterations on the turn time and the straight time
_TTS_SIZES = (4, 32)  # the compiled functions' entry counts (calls are padded to one of them)


def slow_down_times(x0, y0, th0, v0, tx, ty, alpha_v, w, speeds, turn):
    """:func:`turn_then_straight` to a point from the geometric CS guess
    (:func:`cs_turn_time`, a quarter turn where there is none) at each of ``speeds``, in
    compiled calls (:func:`turn_then_straight_compiled`): (total time, NaN where it does not
    converge; turn time; straight time)."""
    speeds = np.asarray(speeds, dtype=float)
    t1, t2, conv, _inside = turn_then_straight_compiled(
        x0, y0, th0, v0, tx, ty, speeds, turn, 0.0, 1.0, alpha_v, w, 0.5 * np.pi / w
    )
    return np.where(conv, t1 + t2, np.nan), t1, t2


def turn_then_straight_compiled(x0, y0, th0, v0, tx, ty, v_bar, turn, radius, circ, alpha_v, w,
                                guess_inside):  # fmt: skip
    """:func:`turn_then_straight` from the guess of :func:`cs_turn_time` (``guess_inside``
    where the goal is inside the turning circle and there is none), for arrays (broadcast
    together), by compiled functions (a loop over the entries in C, not numpy's calls per
    iteration): (tau1, tau2, converged, inside). The same iterations, run to their full count
    (where numpy stops once every entry moves by less than 1e-12 s)."""
    inputs = [a if isinstance(a, np.ndarray) else float(a)
              for a in (x0, y0, th0, v0, tx, ty, v_bar, turn, radius, circ)]  # fmt: skip
    shape = np.broadcast_shapes(*(a.shape for a in inputs if isinstance(a, np.ndarray)))
    n = math.prod(shape)
    out = np.empty((4, n))
    big = _TTS_SIZES[-1]
    for lo in range(0, n, big):
        m = min(big, n - lo)
        k = next(size for size in _TTS_SIZES if size >= m)
        fn = _tts_function(k)
        fn.arg[:3] = (alpha_v, w, guess_inside)
        rows = fn.arg[3:].reshape(k, 10)  # one row per entry, written in place
        for col, a in enumerate(inputs):
            if not isinstance(a, np.ndarray):
                rows[:, col] = a
            elif a.shape == shape:  # no broadcast to make (Problem 2's speed grid)
                rows[:m, col] = a.reshape(-1)[lo : lo + m]
                rows[m:, col] = rows[m - 1, col]
            else:
                rows[:m, col] = np.broadcast_to(a, shape).ravel()[lo : lo + m]
                rows[m:, col] = rows[m - 1, col]
        out[:, lo : lo + m] = fn.call().reshape(4, k)[:, :m]
    t1, t2, conv, inside = (a.reshape(shape) for a in out)
    return t1, t2, conv > 0.5, inside > 0.5


@functools.cache
def _tts_function(k: int):
    from planners.newton import CompiledFunction  # the compiler is installed there

    a = ca.SX.sym("a", 13)  # one entry; mapped over k of them (a loop, not k copies)
    tau1, tau2, conv, inside = _tts_expr(*(a[3 + i] for i in range(10)), a[0], a[1], a[2])
    one_entry = ca.Function("tts_one", [a], [ca.vertcat(tau1, tau2, conv, inside)])
    grid = ca.MX.sym("a", 3 + 10 * k)
    entries = ca.reshape(grid[3:], 10, k)
    res = one_entry.map(k)(ca.vertcat(ca.repmat(grid[:3], 1, k), entries))
    return CompiledFunction(ca.Function(f"tts{k}", [grid], [ca.vec(res.T)]))


def _tts_expr(x0, y0, th0, v0, tx, ty, vb, turn, goal_r, circ, av, w, guess_inside):
    """CasADi expressions of :func:`turn_then_straight` from the guess of
    :func:`cs_turn_time` (``guess_inside`` where there is none), run to its full iteration
    counts: (tau1, tau2, converged, inside)."""
    tau1, inside = _tts_guess(x0, y0, th0, tx, ty, vb, turn, goal_r, circ, w, guess_inside)
    tmax = TWO_PI / w
    for _ in range(_TTS_ITERS[0]):
        tau1, _ = _tts_step(x0, y0, th0, v0, tx, ty, vb, turn, goal_r, circ, av, w, tau1, tmax)
    tau2, conv = _tts_finish(x0, y0, th0, v0, tx, ty, vb, turn, goal_r, circ, av, w, tau1)
    return tau1, tau2, conv, inside


def _tts_guess(x0, y0, th0, tx, ty, vb, turn, goal_r, circ, w, guess_inside):
    """:func:`cs_turn_time`'s guess of the turn time as CasADi expressions: (tau1, inside)."""
    radius = vb / w
    cx = x0 - turn * radius * ca.sin(th0)
    cy = y0 + turn * radius * ca.cos(th0)
    dx, dy = tx - cx, ty - cy
    kk = circ * goal_r - turn * radius
    d2 = dx * dx + dy * dy - kk * kk
    phi = ca.atan2(dy, dx) - ca.atan2(kk, ca.sqrt(ca.fmax(d2, 1e-300)))
    ang = turn * (phi - th0)
    ang = ang - TWO_PI * ca.floor(ang / TWO_PI)
    inside = d2 <= 0
    return ca.if_else(inside, guess_inside, ang / w), inside


def _tts_step(x0, y0, th0, v0, tx, ty, vb, turn, goal_r, circ, av, w, tau1, tmax):
    """One Newton step of :func:`turn_then_straight` on the turn time (kept in [0, tmax]):
    (tau1, the step)."""
    x1, y1, th1, _v = propagate_piece(x0, y0, th0, v0, turn * w, vb, tau1, av, CASADI_OPS)
    ddx, ddy = tx - x1, ty - y1
    c, s = ca.cos(th1), ca.sin(th1)
    f = circ * (c * ddy - s * ddx) - goal_r
    along = c * ddx + s * ddy
    fp = -circ * turn * w * ca.if_else(ca.fabs(along) > 1.0, along, 1.0)
    step = ca.fmin(ca.fmax(-f / fp, -0.5 / w), 0.5 / w)
    return ca.fmin(ca.fmax(tau1 + step, 0.0), tmax), step


def _tts_finish(x0, y0, th0, v0, tx, ty, vb, turn, goal_r, circ, av, w, tau1):
    """:func:`turn_then_straight` after the turn time: (tau2, converged)."""
    x1, y1, th1, v1 = propagate_piece(x0, y0, th0, v0, turn * w, vb, tau1, av, CASADI_OPS)
    ddx, ddy = tx - x1, ty - y1
    c, s = ca.cos(th1), ca.sin(th1)
    lateral = circ * (c * ddy - s * ddx) - goal_r
    along = c * ddx + s * ddy
    dist = ca.fmax(along, 0.0)
    tau2 = dist / vb
    for _ in range(_TTS_ITERS[1]):
        e = ca.exp(-av * tau2)
        d = vb * tau2 + (v1 - vb) * (1.0 - e) / av - dist
        tau2 = ca.fmax(tau2 - d / (vb + (v1 - vb) * e), 0.0)
    return tau2, ca.logic_and(ca.fabs(lateral) < 1e-4, along > 0.0)


def _mapped(factory, consts, arrays) -> list[np.ndarray]:
    """The outputs of the compiled functions ``factory(k)`` (one entry's inputs: ``consts``,
    then one value of each of ``arrays``, broadcast together; k entries a call) for every
    entry, each output in the broadcast shape."""
    arrays = [np.asarray(a, dtype=float) for a in arrays]
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    n, nc = math.prod(shape), len(consts)
    # each column flat, or a number (written into the call's buffer as it is: no stacking)
    cols = [a.reshape(-1) if a.shape == shape else float(a.reshape(-1)[0]) if a.size == 1
            else np.broadcast_to(a, shape).reshape(-1) for a in arrays]  # fmt: skip
    out = np.empty((n, _N_OUT[factory]))
    lo = 0
    while lo < n:
        m = n - lo
        k = next((size for size in _MAP_SIZES if size >= m), _MAP_SIZES[-1])
        if k > 1.5 * m and k > _MAP_SIZES[0]:
            k = max(size for size in _MAP_SIZES if size <= m)
        m = min(m, k)
        fn = factory(k)
        fn.arg[:nc] = consts
        rows = fn.arg[nc:].reshape(k, len(cols))  # one row per entry, written in place
        for j, col in enumerate(cols):
            if isinstance(col, float):
                rows[:, j] = col
            else:
                rows[:m, j] = col[lo : lo + m]
                rows[m:, j] = col[lo + m - 1]
        out[lo : lo + m] = fn.call().reshape(k, -1)[:m]
        lo += m
    return [out[:, j].reshape(shape) for j in range(out.shape[1])]


def _map_function(name: str, n_const: int, n_col: int, one_entry: ca.Function, k: int):
    """``one_entry`` (constants then one entry's columns -> its outputs) mapped over k entries
    (a loop in C, not k copies), as a :class:`planners.newton.CompiledFunction` taking the
    constants then the entries' rows and giving the entries' outputs one entry after another."""
    from planners.newton import CompiledFunction  # the compiler is installed there

    flat = ca.MX.sym("a", n_const + n_col * k)
    entries = ca.reshape(flat[n_const:], n_col, k)
    res = one_entry.map(k)(ca.vertcat(ca.repmat(flat[:n_const], 1, k), entries))
    return CompiledFunction(ca.Function(f"{name}{k}", [flat], [ca.vec(res)]))


@functools.cache
def _prefixed_function(k: int):
    """:func:`prefixed_time` for k entries (:func:`_prefixed_one` mapped)."""
    return _map_function("prefixed", 4, 10, _prefixed_one(), k)


@functools.cache
def _prefixed_one() -> ca.Function:
    """:func:`prefixed_time` for one entry: constants (alpha_v, v_min, v_max, w), then
    (x0, y0, th0, v0, tx, ty, turn, tau0, radius, circ) -> (total, tau1, tau2). Each
    entry's Newton iteration on the turn time stops at its first step under 1e-12 s (numpy's
    stops once every entry's has; from the geometric guess it takes about 3 steps, measured
    over 29,000 entries of random fleets, 0.6 % of them all 12)."""
    a = ca.SX.sym("a", 14)
    av, vmin, vmax, w = a[0], a[1], a[2], a[3]
    x0, y0, th0, v0, tx, ty, turn, tau0, goal_r, circ = (a[4 + i] for i in range(10))
    goal = (tx, ty, vmax, turn, goal_r, circ)
    x1, y1, th1, v1 = propagate_piece(x0, y0, th0, v0, turn * w, vmin, tau0, av, CASADI_OPS)
    tau1, inside = _tts_guess(x1, y1, th1, *goal, w, 0.0)
    start = ca.Function("prefixed_start", [a], [ca.cse(ca.vertcat(x1, y1, th1, v1, tau1, inside))])
    b = ca.SX.sym("b", 19)  # a, then x1, y1, th1, v1 and the turn time
    tau_new, step = _tts_step(*(b[14 + i] for i in range(4)), *goal, av, w, b[18], TWO_PI / w)
    b = ca.vertcat(a, b[14:])
    step_fn = ca.Function(
        "prefixed_step", [b], [ca.cse(ca.vertcat(tau_new, ca.fabs(step) < 1e-12))]
    )
    c = ca.SX.sym("c", 6)  # x1, y1, th1, v1, the turn time, inside
    tau2, conv = _tts_finish(*(c[i] for i in range(4)), *goal, av, w, c[4])
    total = ca.if_else(ca.logic_and(conv, ca.logic_not(c[5])), tau0 + c[4] + tau2, ca.inf)
    finish = ca.Function("prefixed_finish", [ca.vertcat(a, c)],
                         [ca.cse(ca.vertcat(total, c[4], tau2))])  # fmt: skip
    # a step only while the last one was not under 1e-12 s (a switch between the step and
    # keeping the turn time, its arguments computed outside it)
    hold = ca.Function("prefixed_hold", [b], [ca.vertcat(b[18], 1.0)])
    maybe_step = ca.Function.if_else("prefixed_maybe_step", hold, step_fn)
    entry = ca.MX.sym("a", 14)
    state = start(entry)
    tau, done = state[4], ca.MX(0.0)
    for _ in range(_TTS_ITERS[0]):
        res = maybe_step(done, ca.vertcat(entry, state[:4], tau))
        tau, done = res[0], res[1]
    out = finish(ca.vertcat(entry, state[:4], tau, state[5]))
    return ca.Function("prefixed_one", [entry], [out])


@functools.cache
def _pontryagin_function(k: int):
    """:func:`pontryagin_ok` for k entries (:func:`_pontryagin_one` mapped)."""
    return _map_function("pontryagin", 2, 4, _pontryagin_one(), k)


@functools.cache
def _pontryagin_one() -> ca.Function:
    """:func:`pontryagin_ok` for one entry: constants (alpha_v, w), then (tau0, tau1, tau2,
    margin) -> ok (1 or 0). The integral along each turn by recurrences (a
    rotation and a growth factor a point, not three transcendental functions: rounding of a
    few ulps, against tolerances of 1e-9 s and more)."""
    a = ca.SX.sym("a", 6)
    av, w, tau0, tau1, tau2, margin = (a[i] for i in range(6))
    ratio = (ca.exp(-av * tau2) - 1.0) / av
    tol = 1e-9 + 1e-6 * ca.fabs(ratio)
    den = av * av + w * w
    frac = np.linspace(0.0, 1.0, _PONTRYAGIN_POINTS)
    step = 1.0 / (_PONTRYAGIN_POINTS - 1)
    ok = ca.SX(1.0)
    for start, length, fast in ((0.0, tau1, True), (tau1, tau0, False)):
        h = length * step
        grow, cos_h, sin_h = ca.exp(av * h), ca.cos(w * h), ca.sin(w * h)
        e, c, s = ca.exp(av * start), ca.cos(w * start), ca.sin(w * start)
        for j, f in enumerate(frac):
            if j:
                e, c, s = e * grow, c * cos_h - s * sin_h, s * cos_h + c * sin_h
            u = tau1 * f if fast else tau1 + tau0 * f
            d = (e * (av * c + w * s) - av) / den - ratio
            if fast:
                good = ca.logic_or(d >= -tol, u >= tau1 - margin)
            else:
                good = ca.logic_or(d <= tol, u <= tau1 + margin)
            ok = ca.logic_and(ok, good)
    return ca.Function("pontryagin_one", [a], [ok])


_N_OUT = {_prefixed_function: 3, _pontryagin_function: 1}


def warm_up() -> None:
    """Build the closed form's compiled functions (every entry count a call can use), so that
    no decision builds one."""
    for k in _MAP_SIZES:
        _prefixed_function(k)
        _pontryagin_function(k)
