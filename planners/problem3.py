"""Time-Optimal Control Problem 3: one vehicle to a loiter circle of radius R around a target,
reached tangentially in a given direction of circulation (or the faster of the two), minimum
time; the circle is then followed at minimum speed by feedback (:mod:`planners.guidance`).

Extremal structure, two families, both at v_max:

* turn then straight to the tangent point: as Problem 1's extremal (a full-rate turn, its first
  part at v_min if that pays, then straight), but the straight is tangent to the circle with
  the right circulation and the path ends at the tangent point (:mod:`planners.extremal`; the
  costates are Problem 1's, so the same Pontryagin check of the speed command applies);
* turn onto the circle: turn toward the centre, fly straight at it, and turn at the full rate
  the other way round (against the circulation) onto the circle, arriving tangentially at the
  end of that turn (an arc of acos(r/(R+r)), r the turning radius). From far away this is the
  faster one (measured on 50 random pairs: 4-15 % faster). Its start is polished by Newton on
  the default NLP's KKT system (:mod:`planners.newton`), kept only when the KKT conditions hold.

The faster verified answer wins. The families are the whole story when the circle lies clear of
both full-rate turning circles; nearer (or inside the circle), or when neither verifies, the
default NLP is solved from Dubins-to-circle starts instead.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from planners.dubins import cs_to_circle
from planners.extremal import extremal_min_time, plain_extremal, turning_centres_clear
from planners.model import State, VehicleType
from planners.newton import active_from, newton_kkt
from planners.nlp import (
    Solution,
    check_end,
    check_formulation,
    nlp_params,
    pieces_to_z,
    solve_default_nlp,
    z_to_plan,
)
from planners.paper import solve_paper
from planners.problem1 import min_time_without_ipopt

CLEARANCE_FACTOR = 1.05  # the circle must clear both turning circles (radius at v_max) by 5 %


def closed_form_to_circle(
    x0, y0, th0, v0, cx, cy, radius_m, circ, vt: VehicleType, prefix: bool = True
):
    """Problem 3 by the turn-then-straight extremal for arrays (broadcast together; ``circ`` +1
    or -1 per entry): a :class:`planners.extremal.ClosedForm` whose ``valid`` marks the entries
    it settles (with ``prefix`` False only the extremal without a slow prefix is tried)."""
    if prefix:
        cf = extremal_min_time(x0, y0, th0, v0, cx, cy, vt, radius_m, circ)
    else:
        cf = plain_extremal(x0, y0, th0, v0, cx, cy, vt, radius_m, circ)
    r = vt.v_max_mps / vt.turn_rate_max_rps
    clear = turning_centres_clear(
        *(np.asarray(a, float) for a in (x0, y0, th0, cx, cy)),
        vt,
        np.asarray(radius_m, float) + CLEARANCE_FACTOR * r,
    )
    return type(cf)(
        cf.time_s, cf.tau0_s, cf.tau1_s, cf.tau2_s, cf.turn, cf.valid & clear, cf.circulation
    )


def _onto_circle_pieces(
    state: State,
    center: tuple[float, float],
    radius: float,
    circ: int,
    vt: VehicleType,
    toward: tuple[float, float, float, float, float] | None = None,
) -> list[tuple[float, float, float]] | None:
    """Start of the turn-onto-the-circle family: Problem 1's extremal toward the centre, cut
    where a full-rate turn against the circulation ends tangent to the circle. ``toward`` is
    that extremal (time, tau0, tau1, tau2, turn) if already known."""
    w, vmin, vmax = vt.turn_rate_max_rps, vt.v_min_mps, vt.v_max_mps
    r = vmax / w
    if toward is None:
        cf = plain_extremal(
            state.x_m, state.y_m, state.theta_rad, state.speed_mps, center[0], center[1], vt
        )
        toward = tuple(float(a) for a in (cf.time_s, cf.tau0_s, cf.tau1_s, cf.tau2_s, cf.turn))
    t_total, tau0, tau1, tau2, side = toward
    if not math.isfinite(t_total):
        return None
    straight = vmax * tau2 - math.sqrt((radius + r) ** 2 - r * r)
    if straight <= 1.0:
        return None
    turn = side * w
    arc = math.acos(r / (radius + r)) / w
    if tau0 > 1e-6:
        return [(turn, vmin, tau0), (turn, vmax, tau1), (0.0, vmax, straight / vmax),
                (-circ * w, vmax, arc)]  # fmt: skip
    if tau1 <= 1e-2:  # already heading at the centre: straight, then the turn
        third = straight / vmax / 3.0
        return [(0.0, vmax, third)] * 3 + [(-circ * w, vmax, arc)]
    half = 0.5 * straight / vmax
    return [(turn, vmax, tau1), (0.0, vmax, half), (0.0, vmax, half), (-circ * w, vmax, arc)]


def _onto_circle_batch(
    entries: list[tuple[int, int]],
    states: Sequence[State],
    centers: Sequence[tuple[float, float]],
    radii_m: Sequence[float],
    vtypes: Sequence[VehicleType],
    t0_s: float,
    toward: dict[int, tuple[float, float, float, float, float]],
) -> dict[tuple[int, int], object]:
    """Newton (all entries at once) from the turn-onto-the-circle starts; verified plans.
    ``toward`` is each entry's extremal toward its centre (time, tau0, tau1, tau2, turn: both
    circulations' starts cut it)."""
    starts: dict[tuple[int, int], list] = {}
    for i, c in entries:
        pieces = _onto_circle_pieces(states[i], centers[i], radii_m[i], c, vtypes[i], toward[i])
        if pieces is not None and min(p[2] for p in pieces) > 1e-3:
            starts[(i, c)] = pieces
    return _onto_newton(list(starts), starts, states, centers, radii_m, vtypes, t0_s)


def _onto_newton(keys, starts, states, centers, radii_m, vtypes, t0_s: float) -> dict:
    """Newton from the turn-onto-the-circle starts of ``keys`` (all at once): verified plans."""
    if not keys:
        return {}
    Z0 = np.stack([pieces_to_z(starts[(i, c)], vtypes[i]) for i, c in keys])
    Pm = np.stack([nlp_params(states[i], centers[i], vtypes[i], radii_m[i], c) for i, c in keys])
    acts = [active_from(z) for z in Z0]
    Z, _f, ok = newton_kkt(
        Z0, Pm, np.stack([a[0] for a in acts]), np.stack([a[1] for a in acts]), 3
    )
    out = {}
    for (i, c), z, good in zip(keys, Z, ok, strict=True):
        if not good:
            continue
        plan = z_to_plan(z, vtypes[i], t0_s)
        end = plan.final_state(states[i], vtypes[i])
        if check_end(3, end, centers[i], radii_m[i], c)[0]:
            out[(i, c)] = plan
    return out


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
            pieces_to_z([(turn * w, vmax, t_arc), (0.0, vmax, path.segments[1][2] / vmax)], vt)
        )
    if not starts:  # inside the circle: head out radially first
        starts.append(pieces_to_z([(w, vmax, math.pi / w), (0.0, vmax, radius / vmax)], vt))
    return starts


def _check_args(formulation: str, circulation: int, radius_m: float) -> None:
    check_formulation(formulation)
    if circulation not in (-1, 0, 1):
        raise ValueError("circulation must be -1, 0 or +1")
    if not radius_m > 0.0:
        raise ValueError("radius_m must be > 0")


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
    use_closed_form: bool = True,
    ipopt: bool = True,
) -> Solution:
    """Minimum time to reach the circle (``center``, ``radius_m``) tangentially, circulating
    counter-clockwise (+1), clockwise (-1) or whichever is faster (0). ``ipopt`` False: as
    :func:`solve_problem3_batch`."""
    _check_args(formulation, circulation, radius_m)
    if formulation == "default" and use_closed_form:
        return solve_problem3_batch(
            [state], [center], [radius_m], [vt], circulation, t0_s=t0_s, ipopt=ipopt
        )[0]
    start = time.perf_counter()
    best = _solve_nlp(state, center, radius_m, vt, circulation, formulation, n_p, p, t0_s)
    return _with_wall(best, time.perf_counter() - start)


def solve_problem3_batch(
    states: Sequence[State],
    centers: Sequence[tuple[float, float]],
    radii_m: Sequence[float],
    vtypes: Sequence[VehicleType],
    circulation: int = 0,
    *,
    t0_s: float = 0.0,
    ipopt: bool = True,
) -> list[Solution]:
    """Problem 3 (default formulation) for many vehicles at once: the extremal for all of them
    by one vectorised Newton per vehicle type (both circulations when ``circulation`` is 0),
    the NLP for the entries it does not settle (without ``ipopt``: Newton from the NLP's
    starts, or the fastest verified feasible plan:
    :func:`planners.problem1.min_time_without_ipopt`). ``wall_s`` of each answer is the batch's
    wall time shared equally, plus its own NLP time."""
    start = time.perf_counter()
    for r in radii_m:
        _check_args("default", circulation, r)
    n = len(states)
    circs = (1, -1) if circulation == 0 else (circulation,)
    results: list[Solution | None] = [None] * n
    pending: list[tuple[int, int]] = []  # (entry, circulation) the NLP must settle
    cands: dict[tuple[int, int], tuple[float, object, str]] = {}  # verified answers
    clear: list[tuple[int, int]] = []  # entries where the two families are the whole story
    toward: dict[int, tuple[float, float, float, float, float]] = {}
    for vt in dict.fromkeys(vtypes):
        idx = [i for i in range(n) if vtypes[i] == vt]
        st = np.array([states[i].as_array() for i in idx])
        cen = np.array([centers[i] for i in idx], dtype=float)
        rad = np.array([radii_m[i] for i in idx], dtype=float)
        region = turning_centres_clear(
            st[:, 0], st[:, 1], st[:, 2], cen[:, 0], cen[:, 1], vt,
            rad + CLEARANCE_FACTOR * vt.v_max_mps / vt.turn_rate_max_rps,
        )  # fmt: skip
        near = [i for a, i in enumerate(idx) if not region[a]]
        pending.extend((i, c) for i in near for c in circs)  # the families are not the story
        rows = np.flatnonzero(region)
        if not rows.size:
            continue
        # One compiled extremal call for the clear entries: the turn-then-straight family to
        # the circle for each circulation (columns 0..), and the extremal toward the centre
        # that the turn-onto-the-circle starts cut (last column), every entry on its own.
        goal_r = np.concatenate(
            [np.repeat(rad[rows, None], len(circs), 1), np.zeros((rows.size, 1))], axis=1
        )
        goal_c = np.array([*circs, 1.0], dtype=float)[None, :]
        s_c, c_c = st[rows][:, None], cen[rows][:, None]
        cf = plain_extremal(s_c[..., 0], s_c[..., 1], s_c[..., 2], s_c[..., 3], c_c[..., 0],
                            c_c[..., 1], vt, goal_r, goal_c)  # fmt: skip
        last = len(circs)
        for a, row in enumerate(rows):
            i = idx[row]
            toward[i] = tuple(
                float(x[a, last]) for x in (cf.time_s, cf.tau0_s, cf.tau1_s, cf.tau2_s, cf.turn)
            )
            for b, c in enumerate(circs):
                clear.append((i, c))
                if cf.valid[a, b]:
                    plan = cf.plan((a, b), vt, t0_s)
                    cands[(i, c)] = (float(cf.time_s[a, b]), plan, "closed-form")
    onto = _onto_circle_batch(clear, states, centers, radii_m, vtypes, t0_s, toward)
    for key, plan in onto.items():
        if key not in cands or plan.duration_s < cands[key][0]:
            cands[key] = (plan.duration_s, plan, "newton")
    for key in clear:
        if key in cands:
            continue
        i, c = key  # neither family verified: the slow prefix, then the NLP
        s_i = states[i]
        cf = closed_form_to_circle(
            s_i.x_m, s_i.y_m, s_i.theta_rad, s_i.speed_mps, centers[i][0], centers[i][1],
            radii_m[i], float(c), vtypes[i],
        )  # fmt: skip
        if bool(cf.valid):
            cands[key] = (float(cf.time_s), cf.plan((), vtypes[i], t0_s), "closed-form")
        else:
            pending.append(key)
    best: dict[int, tuple[float, int, object, str]] = {}
    for (i, c), (t, plan, method) in cands.items():
        if i not in best or t < best[i][0]:
            best[i] = (t, c, plan, method)
    shared = (time.perf_counter() - start) / max(n, 1)
    for i, (t, c, plan, method) in best.items():
        results[i] = Solution(
            3, "optimal", "default", t, plan, method=method, wall_s=shared, circulation=c,
        )  # fmt: skip
    for i, c in pending:
        t_nlp = time.perf_counter()
        if ipopt:
            sol = _solve_nlp(states[i], centers[i], radii_m[i], vtypes[i], c, "default", 5, 10,
                             t0_s)  # fmt: skip
        else:
            starts = _problem3_start(states[i], centers[i], radii_m[i], c, vtypes[i])
            sol = min_time_without_ipopt(
                3, states[i], centers[i], vtypes[i], starts, radii_m[i], c, t0_s
            )
        wall = shared + time.perf_counter() - t_nlp
        prev = results[i]
        if sol.ok and (prev is None or not prev.ok or sol.time_s < prev.time_s):
            results[i] = _with_wall(sol, wall + (prev.wall_s if prev is not None else 0.0))
        elif prev is None:
            results[i] = _with_wall(sol, wall)
        else:
            results[i] = _with_wall(prev, prev.wall_s + wall - shared)
    return [r for r in results if r is not None]


def _solve_nlp(
    state: State,
    center: tuple[float, float],
    radius_m: float,
    vt: VehicleType,
    circulation: int,
    formulation: str,
    n_p: int,
    p: int,
    t0_s: float,
) -> Solution:
    best: Solution | None = None
    msg = ""
    for circ in (1, -1) if circulation == 0 else (circulation,):
        if formulation == "paper":
            plan, msg = solve_paper(3, state, center, vt, n_p, p, radius_m, circ, t0_s, 0.3)
        else:
            starts = _problem3_start(state, center, radius_m, circ, vt)
            plan, _, msg = solve_default_nlp(3, state, center, vt, starts, radius_m, circ, t0_s)
        if plan is not None and (best is None or plan.duration_s < best.time_s):
            best = Solution(
                3, "optimal", formulation, plan.duration_s, plan, method="nlp", message=msg,
                circulation=circ,
            )  # fmt: skip
    if best is None:
        return Solution(3, "failed", formulation, None, None, message=msg)
    return best


def _with_wall(sol: Solution, wall_s: float) -> Solution:
    return Solution(
        sol.problem, sol.status, sol.formulation, sol.time_s, sol.plan, sol.energy, sol.method,
        wall_s, sol.message, sol.circulation,
    )  # fmt: skip
