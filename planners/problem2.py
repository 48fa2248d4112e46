"""Time-Optimal Control Problem 2: one vehicle to a target point at a given terminal time T (the
group's, by the paper's theorem the slowest member's minimum time), minimum energy
(:func:`planners.model.piece_energy`).

Extremal structure (what the default NLP's answers look like, and Pontryagin's conditions
say): the heading error to the final straight decays as a pendulum-like extremal, at the full
rate while it is large, then ever more gently; the speed command bangs to a cruise speed that is
then held (a singular arc), slower than v_max by just what T asks for. So the group's time is
reached by flying slower, turning less hard, or, when v_min is still too fast, by lengthening
the path (an S-turn or a loop).

Fast path: those families are written in the default NLP's variables (4 pieces: a full-rate
turn, two tapering turns, a straight; or the detours) and solved by Newton's method on the
NLP's own KKT system (all vehicles of a decision, and several starts, in one batch; one
buffered CasADi call an iteration, :mod:`planners.newton`), with an active-set update for the
bounds (full turn rate, speed command at v_min or v_max). A Newton answer is kept only when it
satisfies the NLP's optimality conditions: stationarity, the multipliers of the active bounds of
the right sign, a positive semi-definite reduced Hessian, and the exact end state at the target
at T; otherwise the NLP (IPOPT) is solved from the starts, as before. A replan starts from the
previous plan (warm): Newton on the NLP of the pieces still to fly (fewer than four once some
are flown), about ten iterations when the state has only drifted; the cold starts only if that
does not verify.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planners.extremal import cs_turn_time, turn_then_straight
from planners.model import RatePlan, State, VehicleType, propagate_piece
from planners.newton import _active_from, _split_to_n, newton_kkt
from planners.nlp import (
    N_PIECES,
    Solution,
    _check_end,
    _check_formulation,
    _params,
    _pieces_to_z,
    _shift_plan,
    _solve_default_nlp,
    _z_to_plan,
    plan_energy,
)
from planners.paper import _solve_paper
from planners.problem1 import solve_problem1

WARM_RHO0 = 0.3  # Newton's first proximal term from a warm start
WARM_MIN_PIECE_S = 0.05  # a warm start's pieces shorter than this are dropped (nearly flown)
# the default NLP's typical tapered turn: rate fractions and durations after the full-rate part
TAPER = ((0.55, 1.5), (0.19, 3.1))


@dataclass(frozen=True)
class Problem2Task:
    """One fixed-time problem for the batch solver."""

    state: State
    target: tuple[float, float]
    vtype: VehicleType
    time_s: float
    t0_s: float = 0.0
    warm: RatePlan | None = None
    min_time: Solution | None = None


# --------------------------------------------------------------------------- starts


def _taper_pieces(
    state: State, target: tuple[float, float], vt: VehicleType, T: float, p1: RatePlan
) -> list[tuple[float, float, float]] | None:
    """The slow-down family's start: a constant-speed turn-then-straight that takes T
    (:func:`_slow_pieces`) reshaped as the NLP's answers look: a full-rate turn, two tapering
    turns, a straight."""
    pieces = _slow_pieces(state, target, vt, T, p1)
    if len(pieces) != 2:
        return None
    (om, vb, t_turn), _straight = pieces
    w = vt.turn_rate_max_rps
    turn = 1.0 if om >= 0 else -1.0
    taper_turn = sum(f * d for f, d in TAPER)
    taper_time = sum(d for _, d in TAPER)
    if t_turn >= 1.0 + taper_turn:
        r, first = 1.0, t_turn - taper_turn
    else:
        r, first = t_turn / (1.0 + taper_turn), 1.0
    rest = T - first - taper_time
    if rest <= 1.0:
        return None
    out = [(turn * r * w, vb, first)]
    out += [(turn * r * f * w, vb, d) for f, d in TAPER]
    return [*out, (0.0, vb, rest)]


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
        _pieces_to_z(_slow_pieces(state, target, vt, T, p1), vt),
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


def _slow_pieces(
    state: State, target: tuple[float, float], vt: VehicleType, T: float, p1: RatePlan
) -> list[tuple[float, float, float]]:
    """A feasible-looking start for the fixed-time problem: the turn-then-straight path at the
    constant speed command that takes T; if even v_min is too fast, first orbit at full rate."""
    w, vmin, vmax = vt.turn_rate_max_rps, vt.v_min_mps, vt.v_max_mps
    first_turn = next((om for om in p1.omega_rps if abs(om) > 1e-9), 1.0)
    turn = 1.0 if first_turn > 0 else -1.0
    speeds = np.linspace(vmin, vmax, 28)

    def ts_times(st: State, speeds=speeds) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        guess = cs_turn_time(
            st.x_m, st.y_m, st.theta_rad, target[0], target[1], speeds / w, w, turn
        )
        guess = np.where(np.isnan(guess), 0.5 * np.pi / w, guess)
        t1, t2, conv, _ = turn_then_straight(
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
        return list(zip(p1.omega_rps, p1.v_bar_mps, p1.tau_s, strict=True))
    if np.nanmax(total) >= T:  # slowing down alone is enough: the speed that takes T
        good = np.isfinite(total)
        order = np.argsort(total[good])
        v_star = float(np.interp(T, total[good][order], speeds[good][order]))
        _, a1, a2 = ts_times(state, np.array([v_star]))
        return [(turn * w, v_star, float(a1[0])), (0.0, v_star, float(a2[0]))]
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
    return [(turn * w, vmin, loop), (turn * w, vmin, float(a1[0])), (0.0, vmin, float(a2[0]))]


# --------------------------------------------------------------------------- solvers


def _newton_batch(
    entries: list[tuple[int, np.ndarray]], params: list[np.ndarray], rho0: float | None = None
) -> dict[int, list[tuple[float, np.ndarray]]]:
    """Newton from each (task index, start); verified answers per task as (objective, z)."""
    out: dict[int, list[tuple[float, np.ndarray]]] = {}
    for size in sorted({len(z) for _, z in entries}):  # one batch per number of pieces
        group = [(i, z) for i, z in entries if len(z) == size]
        Z0 = np.stack([z for _, z in group])
        Pm = np.stack([params[i] for i, _ in group])
        acts = [_active_from(z) for z in Z0]
        rate, q = np.stack([a[0] for a in acts]), np.stack([a[1] for a in acts])
        Z, f, ok = newton_kkt(Z0, Pm, rate, q, rho0=rho0)
        for (i, _), z, fi, good in zip(group, Z, f, ok, strict=True):
            if good:
                out.setdefault(i, []).append((float(fi), z))
    return out


def _accept(task: Problem2Task, z: np.ndarray) -> RatePlan | None:
    """The plan of a Newton answer if its exact end state is at the target at T."""
    plan = _z_to_plan(z, task.vtype, task.t0_s)
    good, _ = _check_end(2, plan.final_state(task.state, task.vtype), task.target, 0.0, 0)
    if good and abs(plan.duration_s - task.time_s) <= 1e-6:
        return plan
    return None


def solve_problem2_batch(tasks: Sequence[Problem2Task], *, use_fast: bool = True) -> list[Solution]:
    """Problem 2 (default formulation) for many vehicles at once. Newton from the warm start
    (a replan) or the slow-down family's start for all of them in one batch; for those left,
    Newton from the detour starts (S-turn, loop, stretched minimum-time plan) in one batch;
    for those still left, the NLP. ``wall_s`` of each answer is its share of the batch stages
    it took part in, plus its own NLP time."""
    n = len(tasks)
    results: list[Solution | None] = [None] * n
    walls = np.zeros(n)
    params = [_params(t.state, t.target, t.vtype, t.time_s) for t in tasks]
    min_times: list[Solution | None] = [t.min_time for t in tasks]
    t_stage = time.perf_counter()
    for i, t in enumerate(tasks):
        if not (math.isfinite(t.time_s) and t.time_s > 0.0):
            results[i] = Solution(
                2, "infeasible", "default", None, None, message="time_s must be > 0"
            )
    first: list[tuple[int, np.ndarray]] = []
    short: list[tuple[int, np.ndarray]] = []  # warm starts (the rest of the previous plan)
    tried_taper = set()
    for i, t in enumerate(tasks):
        if results[i] is not None or not use_fast:
            continue
        if t.warm is not None:
            # the rest of the previous plan, if it still has all its pieces (once some are
            # flown, splitting the last one gives Newton identical pieces to wander along)
            rest = _shift_plan(t.warm, t.t0_s, t.time_s)
            if len(rest) == N_PIECES and min(p[2] for p in rest) > 1e-3:
                short.append((i, _pieces_to_z(rest, t.vtype)))
                continue
            # once pieces are flown, the NLP of the pieces left (splitting one would give
            # Newton identical pieces to wander along); a piece nearly flown goes with it
            rest = [p for p in rest if p[2] > WARM_MIN_PIECE_S]
            if rest and sum(p[2] for p in rest) > 0.5 * t.time_s:
                scale = t.time_s / sum(p[2] for p in rest)
                rest = [(om, vb, tau * scale) for om, vb, tau in rest]
                short.append((i, _pieces_to_z(rest, t.vtype, len(rest))))
                continue
        z = _taper_start(t, min_times, i)
        if z is not None:
            tried_taper.add(i)
            first.append((i, z))
    if short:  # the warm starts first: most replans end there
        _take(tasks, _newton_batch(short, params, WARM_RHO0), results, "newton")
        for i, _ in short:
            if results[i] is None:
                z = _taper_start(tasks[i], min_times, i)
                if z is not None:
                    tried_taper.add(i)
                    first.append((i, z))
    found = _newton_batch(first, params)
    _take(tasks, found, results, "newton")
    _share(walls, [i for i, _ in first + short], time.perf_counter() - t_stage)
    # infeasible ones and the detour starts
    t_stage = time.perf_counter()
    second: list[tuple[int, np.ndarray]] = []
    for i, t in enumerate(tasks):
        if results[i] is not None:
            continue
        mt = _min_time(t, min_times, i)
        if mt.ok and t.time_s < mt.time_s - 1e-6:
            results[i] = Solution(
                2, "infeasible", "default", None, None,
                message=f"time_s below the minimum time {mt.time_s:.3f} s",
            )  # fmt: skip
            continue
        if use_fast and mt.ok:
            z = None if i in tried_taper else _taper_start(t, min_times, i)
            if z is not None:
                second.append((i, z))
            for z in _problem2_starts(t.state, t.target, t.vtype, t.time_s, mt.plan):
                pieces = _split_to_n(list(_pieces_of(z, t)))
                if len(pieces) == N_PIECES:
                    second.append((i, _pieces_to_z(pieces, t.vtype)))
    found = _newton_batch(second, params)
    _take(tasks, found, results, "newton")
    _share(walls, [i for i, _ in second], time.perf_counter() - t_stage)
    for i, t in enumerate(tasks):
        if results[i] is not None:
            continue
        t_nlp = time.perf_counter()
        mt = _min_time(t, min_times, i)
        plan, msg = None, ""
        if t.warm is not None:
            start_z = [_pieces_to_z(_shift_plan(t.warm, t.t0_s, t.time_s), t.vtype)]
            plan, _, msg = _solve_default_nlp(
                2, t.state, t.target, t.vtype, start_z, t.time_s, t0_s=t.t0_s
            )
        if plan is None and mt.ok:
            starts = _problem2_starts(t.state, t.target, t.vtype, t.time_s, mt.plan)
            plan, _, msg = _solve_default_nlp(
                2, t.state, t.target, t.vtype, starts, t.time_s, t0_s=t.t0_s, first_success=True
            )
        elif not mt.ok:
            msg = "minimum time unknown: " + mt.message
        walls[i] += time.perf_counter() - t_nlp
        if plan is None:
            results[i] = Solution(2, "failed", "default", None, None, message=msg)
        else:
            results[i] = _solution(t, plan, "nlp", msg)
    return [_rewall(r, w) for r, w in zip(results, walls, strict=True)]


def _taper_start(t: Problem2Task, min_times: list, i: int) -> np.ndarray | None:
    mt = _min_time(t, min_times, i)
    if not mt.ok or t.time_s < mt.time_s - 1e-6:
        return None
    pieces = _taper_pieces(t.state, t.target, t.vtype, t.time_s, mt.plan)
    return None if pieces is None else _pieces_to_z(pieces, t.vtype)


def _pieces_of(z: np.ndarray, t: Problem2Task):
    plan = _z_to_plan(z, t.vtype, 0.0)
    return zip(plan.omega_rps, plan.v_bar_mps, plan.tau_s, strict=True)


def _min_time(t: Problem2Task, cache: list, i: int) -> Solution:
    if cache[i] is None:
        cache[i] = solve_problem1(t.state, t.target, t.vtype, t0_s=t.t0_s)
    return cache[i]


def _take(tasks, found, results, method: str) -> None:
    for i, cands in found.items():
        for _f, z in sorted(cands, key=lambda c: c[0]):
            plan = _accept(tasks[i], z)
            if plan is not None:
                results[i] = _solution(tasks[i], plan, method, "KKT conditions hold")
                break


def _share(walls: np.ndarray, idx: list[int], wall_s: float) -> None:
    if idx:
        uniq = sorted(set(idx))
        walls[uniq] += wall_s / len(uniq)


def _solution(t: Problem2Task, plan: RatePlan, method: str, msg: str) -> Solution:
    return Solution(
        2, "optimal", "default", t.time_s, plan, energy=plan_energy(plan, t.state, t.vtype),
        method=method, message=msg,
    )  # fmt: skip


def _rewall(sol: Solution, wall_s: float) -> Solution:
    return Solution(
        sol.problem, sol.status, sol.formulation, sol.time_s, sol.plan, sol.energy, sol.method,
        float(wall_s), sol.message, sol.circulation,
    )  # fmt: skip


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
    use_fast: bool = True,
) -> Solution:
    """Minimum energy for one vehicle to reach ``target`` exactly ``time_s`` after ``t0_s``.

    Infeasible when ``time_s`` is below the vehicle's minimum time (Problem 1). ``warm`` is a
    previous plan (e.g. the last replan), tried first; ``min_time`` a known Problem 1 answer.
    ``use_fast`` False skips the Newton path (the NLP alone, as a reference)."""
    _check_formulation(formulation)
    start = time.perf_counter()
    if formulation == "default":
        task = Problem2Task(state, target, vt, time_s, t0_s, warm, min_time)
        sol = solve_problem2_batch([task], use_fast=use_fast)[0]
        return _rewall(sol, time.perf_counter() - start)
    if not (math.isfinite(time_s) and time_s > 0.0):
        return Solution(2, "infeasible", formulation, None, None, message="time_s must be > 0")
    plan, msg = _solve_paper(2, state, target, vt, n_p, p, time_s, 0, t0_s, 0.3)
    if plan is None:
        if min_time is None:
            min_time = solve_problem1(state, target, vt, t0_s=t0_s)
        if min_time.ok and time_s < min_time.time_s - 1e-6:
            return Solution(
                2, "infeasible", formulation, None, None, wall_s=time.perf_counter() - start,
                message=f"time_s below the minimum time {min_time.time_s:.3f} s",
            )  # fmt: skip
    wall = time.perf_counter() - start
    if plan is None:
        return Solution(2, "failed", formulation, None, None, wall_s=wall, message=msg)
    return Solution(
        2, "optimal", formulation, time_s, plan, energy=None, method="nlp", wall_s=wall,
        message=msg,
    )  # fmt: skip
