"""Time-Optimal Control Problem 1: one vehicle to a target point, free terminal time, minimum
time (constraint (7)).

The default formulation first tries the closed-form extremal (:mod:`planners.extremal`: full-rate
turn, its first part at v_min if that pays, then straight at v_max, with the speed lag), kept
only when it satisfies Pontryagin's conditions for the speed command and the target lies outside
both turning circles; otherwise (targets near or inside the turning circle) the NLP
(:mod:`planners.nlp`) is solved from Dubins-type warm starts. The paper's formulation is
:mod:`planners.paper`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from planners.extremal import (
    ClosedForm,
    extremal_min_time,
    turn_then_straight_compiled,
    turning_centres_clear,
)
from planners.model import TWO_PI, State, VehicleType, propagate_piece
from planners.newton import active_from, newton_kkt, restore_feasibility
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


def closed_form_min_time(x0, y0, th0, v0, tx, ty, vt: VehicleType, n_grid: int = 16) -> ClosedForm:
    """Problem 1 for many vehicle-target pairs at once (arrays broadcast together). ``valid``
    marks the pairs the closed form settles: Pontryagin's conditions hold and the target lies
    outside both turning circles (inside, or at the edge of one, turning the short way needs two
    turns, the CC family, or a tighter, slower turn, which the NLP explores instead)."""
    cf = extremal_min_time(x0, y0, th0, v0, tx, ty, vt, n_grid=n_grid)
    r = vt.v_max_mps / vt.turn_rate_max_rps
    clear = turning_centres_clear(
        *(np.asarray(a, float) for a in (x0, y0, th0, tx, ty)), vt, 1.05 * r
    )
    return ClosedForm(
        cf.time_s, cf.tau0_s, cf.tau1_s, cf.tau2_s, cf.turn, cf.valid & clear, cf.circulation
    )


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
            starts.append(pieces_to_z(cf, vt))
        if cf is None or dist < 4.0 * vmax / w:
            t_arc = math.pi / w
            starts.append(
                pieces_to_z(
                    [
                        (-turn * w, vmin, 0.3 * t_arc),
                        (turn * w, vmin, t_arc),
                        (0.0, vmax, dist / vmax + 1.0),
                    ],
                    vt,
                )
            )
    return starts


def _turn_back_starts(state: State, target: tuple[float, float], vt: VehicleType) -> list:
    """More starts of the turn-away-then-back family for Newton (no IPOPT to explore from the
    others): the turn back partly at v_min (tighter) and then at v_max, as the NLP's answers
    near the turning circle have it, then a straight."""
    w, vmin, vmax = vt.turn_rate_max_rps, vt.v_min_mps, vt.v_max_mps
    dist = math.hypot(target[0] - state.x_m, target[1] - state.y_m)
    if dist >= 4.0 * vmax / w:
        return []
    t_arc = math.pi / w
    out = []
    for turn in (1.0, -1.0):
        for away, back in TURN_BACK_FRACTIONS:
            straight = max(dist / vmax - 1.0, 0.5)
            pieces = [(-turn * w, vmin, away * t_arc), (turn * w, vmin, back * t_arc),
                      (turn * w, vmax, 0.3 * t_arc), (0.0, vmax, straight)]  # fmt: skip
            out.append(pieces_to_z(pieces, vt))
    return out


# The turn-away-then-back starts: (away, back) as fractions of a half turn at the full rate.
TURN_BACK_FRACTIONS = ((0.2, 1.0), (0.1, 0.6), (0.4, 1.3))
# Spare starts (indices into TURN_BACK_FRACTIONS): Newton runs from them only where no other
# start gives a verified optimum. On 900 seeded pairs the closed form does not settle (within
# five turning radii, every bearing and heading, both types) the (0.1, 0.6) starts never gave
# the fastest verified answer, not even a tie, while costing two of the 9-10 Newton runs.
TURN_BACK_SPARE = (1,)


def _turn_back_spare(n_first: int, n_turn_back: int) -> list[bool]:
    """Which of ``n_first`` Problem 1 starts then ``n_turn_back`` turn-back starts are spare."""
    k = len(TURN_BACK_FRACTIONS)
    spare = [False] * n_first
    spare += [(m % k) in TURN_BACK_SPARE for m in range(n_turn_back)]
    return spare


def _one_side(state: State, target: tuple[float, float], vt: VehicleType, turn: float):
    """The slow-prefix extremal on side ``turn`` (the best of a grid of prefix lengths), as
    pieces, or None: :func:`planners.extremal.prefixed_time` with its turn-then-straight
    iterations in one compiled call for the whole grid."""
    w, vmin, vmax, av = vt.turn_rate_max_rps, vt.v_min_mps, vt.v_max_mps, vt.alpha_v
    grid = np.linspace(0.0, TWO_PI / w, 24)
    x1, y1, th1, v1 = propagate_piece(
        state.x_m, state.y_m, state.theta_rad, state.speed_mps, turn * w, vmin, grid, av
    )
    tau1, tau2, conv, inside = turn_then_straight_compiled(
        x1, y1, th1, v1, target[0], target[1], vmax, turn, 0.0, 1.0, av, w, 0.0
    )
    total = np.where(conv & ~inside, grid + tau1 + tau2, np.inf)
    k = int(np.argmin(total))
    if not np.isfinite(total[k]):
        return None
    return [(turn * w, vmin, grid[k]), (turn * w, vmax, tau1[k]), (0.0, vmax, tau2[k])]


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
    ipopt: bool = True,
) -> Solution:
    """Minimum time for one vehicle to reach ``target`` (x_m, y_m). ``ipopt`` False (default
    formulation) never calls IPOPT: where the closed form does not settle the pair, Newton on
    the NLP's KKT system from the same starts, or failing that the fastest verified feasible
    plan (status 'feasible')."""
    check_formulation(formulation)
    start = time.perf_counter()
    if formulation == "paper":
        plan, msg = solve_paper(1, state, target, vt, n_p, p, 0.0, 0, t0_s, initial_dt_s)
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
    if not ipopt:
        first, back = _problem1_starts(state, target, vt), _turn_back_starts(state, target, vt)
        sol = min_time_without_ipopt(
            1, state, target, vt, first + back, t0_s=t0_s,
            spare=_turn_back_spare(len(first), len(back)),
        )  # fmt: skip
        return _with_wall(sol, time.perf_counter() - start)
    plan, _f, msg = solve_default_nlp(
        1, state, target, vt, _problem1_starts(state, target, vt), t0_s=t0_s
    )
    wall = time.perf_counter() - start
    if plan is None:
        return Solution(1, "failed", formulation, None, None, wall_s=wall, message=msg)
    return Solution(
        1, "optimal", formulation, plan.duration_s, plan, method="nlp", wall_s=wall, message=msg
    )


def min_time_without_ipopt(
    problem: int,
    state: State,
    center: tuple[float, float],
    vt: VehicleType,
    starts: list,
    radius_m: float = 0.0,
    circ: int = 0,
    t0_s: float = 0.0,
    spare: list[bool] | None = None,
) -> Solution:
    """A minimum-time problem (1, or 3 with ``radius_m`` and ``circ``) of the default NLP
    without IPOPT: Newton on its KKT system from every start, the fastest answer that
    verifies (or a start feasible as it is and faster still); if none verifies, the fastest
    start that is feasible as it is or once restored to the terminal conditions (Gauss-Newton:
    :func:`planners.newton.restore_feasibility`), status 'feasible'. Starts marked ``spare``
    (one flag per start) are polished only where no other start's answer verifies."""
    P = nlp_params(state, center, vt, radius_m, circ)
    Z0 = np.stack(starts)
    spare_mask = np.zeros(len(Z0), dtype=bool) if spare is None else np.array(spare, dtype=bool)
    Z, ok = Z0.copy(), np.zeros(len(Z0), dtype=bool)

    def polish(rows: np.ndarray) -> None:
        if not rows.size:
            return
        acts = [active_from(z) for z in Z0[rows]]
        Z[rows], _f, ok[rows] = newton_kkt(
            Z0[rows], np.repeat(P[None], rows.size, 0), np.stack([a[0] for a in acts]),
            np.stack([a[1] for a in acts]), problem,
        )  # fmt: skip

    def verified(z: np.ndarray):
        plan = z_to_plan(z, vt, t0_s)
        good, _ = check_end(problem, plan.final_state(state, vt), center, radius_m, circ)
        return plan if good else None

    polish(np.flatnonzero(~spare_mask))
    optimal = [pl for z, good in zip(Z, ok, strict=True) if good and (pl := verified(z))]
    if not optimal and spare_mask.any():
        polish(np.flatnonzero(spare_mask))
        optimal = [pl for z, good in zip(Z, ok, strict=True) if good and (pl := verified(z))]
    feasible = [pl for z in Z0 if (pl := verified(z)) is not None]
    if optimal:
        plan = min(optimal + feasible, key=lambda pl: pl.duration_s)
        return Solution(problem, "optimal", "default", plan.duration_s, plan, method="newton",
                        message="KKT conditions hold", circulation=circ)  # fmt: skip
    for z in [*Z, *Z0]:
        zf = restore_feasibility(z, P, problem) if np.isfinite(z).all() else None
        if zf is not None and (pl := verified(zf)) is not None:
            feasible.append(pl)
    if not feasible:
        return Solution(problem, "failed", "default", None, None,
                        message="no verified plan without IPOPT")  # fmt: skip
    plan = min(feasible, key=lambda pl: pl.duration_s)
    return Solution(problem, "feasible", "default", plan.duration_s, plan, method="feasible",
                    message="a feasible start (not shown optimal)", circulation=circ)  # fmt: skip


def _with_wall(sol: Solution, wall_s: float) -> Solution:
    return Solution(
        sol.problem, sol.status, sol.formulation, sol.time_s, sol.plan, sol.energy, sol.method,
        wall_s, sol.message, sol.circulation,
    )  # fmt: skip
