"""The default formulation's NLP (free switching times), shared by Problems 1-3: its CasADi
expressions, its IPOPT solver, the conversions between decision vectors and plans, the exact
end-state check of an answer, and the :class:`Solution` record.

Free switching times: ``N_PIECES`` pieces, each with its own duration, a constant heading *rate*
(theta_bar = theta + rate / alpha_theta), decided as the piece's heading change with |change| <=
turn_rate_max x duration, so (3) holds exactly, and a constant speed command in [v_min, v_max]
(so (2) holds). Each piece is integrated exactly (:func:`planners.model.propagate_piece`), so
the optimiser sees model (1) without discretisation error. Each NLP is built once per (problem,
size) and called with parameters.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca
import numpy as np

from planners.model import (
    MATH_OPS,
    CommandPlan,
    RatePlan,
    State,
    VehicleType,
    lag_response,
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

IPOPT_OPTS = {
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
    """Answer to one time-optimal control problem. ``status`` is 'optimal', 'feasible' (a
    verified feasible plan, not shown optimal: the fast paths' answer where IPOPT is not to
    be waited on), 'infeasible' or 'failed'; ``time_s`` is None unless ``ok``. ``plan``
    starts at the time the problem was posed (``RatePlan`` for the default formulation,
    ``CommandPlan`` for ``paper``)."""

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
        """A plan to fly: optimal, or verified feasible."""
        return self.status in ("optimal", "feasible")


def nlp_params(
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


def terminal_residuals(problem: int, x, y, th, P):
    """Terminal constraints in km: the point (Problems 1, 2) or tangency to the circle (3)."""
    if problem == 3:
        radius, circ = P[9], P[10]
        radial = (x * ca.cos(th) + y * ca.sin(th)) / POS_SCALE_M
        along = (circ * (x * ca.sin(th) - y * ca.cos(th)) - radius) / POS_SCALE_M
        return [radial, along]
    return [x / POS_SCALE_M, y / POS_SCALE_M]


# --------------------------------------------------------------------------- default NLP


def default_expressions(problem: int, n: int = N_PIECES):
    """The default formulation's decision vector, parameters, objective and constraints (CasADi
    SX), shared by the IPOPT solver and the Newton-KKT functions of the fast paths."""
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
        omega = d[k] * w * T_SCALE_S / (ca.fmax(tau, 0.0) + TAU_EPS_S)
        vb = vmin + q[k] * (vmax - vmin)
        energy += piece_energy(v, omega, vb, tau, av, vmin, vmax, w, CASADI_OPS)
        x, y, th, v = propagate_piece(x, y, th, v, omega, vb, tau, av, CASADI_OPS)
    g = terminal_residuals(problem, x, y, th, P)
    if problem == 2:
        # A tiny quadratic term keeps the Hessian regular in the directions of pieces that
        # collapse to zero duration (measured: fewer failed starts, faster solves).
        f = energy / T_SCALE_S + 1e-5 * ca.sumsqr(ca.vertcat(d, q))
        g.append(ca.sum1(s) - P[9] / T_SCALE_S)
    else:
        f = ca.sum1(s)
    return ca.vertcat(d, q, s), P, f, g, (d, q, s)


def default_nlp(problem: int, n: int = N_PIECES) -> ca.Function:
    """The default formulation's IPOPT solver for one problem (built once: ``(2)`` and
    ``(2, 4)`` are the same solver, one cache key)."""
    return _build_nlp(int(problem), int(n))


@functools.cache
def _build_nlp(problem: int, n: int) -> ca.Function:
    z, P, f, g, (d, _q, s) = default_expressions(problem, n)
    g = [*g, s - d, s + d]  # constraint (3): |heading change| <= w_max * duration
    nlp = {"x": z, "p": P, "f": f, "g": ca.vertcat(*g)}
    return ca.nlpsol(f"default_p{problem}", "ipopt", nlp, IPOPT_OPTS)


ipopt_solves = 0  # IPOPT solves of the default NLP in this process, a count to read (tests)
TAU_EPS_S = 1e-6  # with tau clipped at 0 (IPOPT relaxes bounds slightly), never divides by 0


def _default_bounds(n: int = N_PIECES) -> tuple[np.ndarray, np.ndarray]:
    lbx = np.concatenate([-np.full(n, 200.0), np.zeros(n), np.zeros(n)])
    ubx = np.concatenate([np.full(n, 200.0), np.ones(n), np.full(n, 200.0)])
    return lbx, ubx


def _constraint_bounds(problem: int, n: int = N_PIECES) -> tuple[np.ndarray, np.ndarray]:
    n_eq = 3 if problem == 2 else 2
    lbg = np.zeros(n_eq + 2 * n)
    ubg = np.concatenate([np.zeros(n_eq), np.full(2 * n, np.inf)])
    return lbg, ubg


def pieces_to_z(
    pieces: list[tuple[float, float, float]], vt: VehicleType, n: int = N_PIECES
) -> np.ndarray:
    """(omega, v_bar, tau) pieces to the scaled decision vector, padded to ``n`` pieces."""
    pieces = [p for p in pieces if p[2] > 1e-9] or [(0.0, vt.v_max_mps, 1.0)]
    while len(pieces) < n:
        om, vb, _ = pieces[-1]
        pieces.append((om, vb, 0.0))
    if len(pieces) > n:
        raise ValueError(f"a warm start has {len(pieces)} pieces, more than {n}")
    w, dv = vt.turn_rate_max_rps, vt.v_max_mps - vt.v_min_mps
    s = [tau / T_SCALE_S for _, _, tau in pieces]
    # min/max, not np.clip: the same values, without numpy's cost on scalars (10 starts a pair)
    d = [min(max(om / w, -1.0), 1.0) * sk for (om, _, _), sk in zip(pieces, s, strict=True)]
    q = [min(max((vb - vt.v_min_mps) / dv, 0.0), 1.0) for _, vb, _ in pieces]
    return np.array(d + q + s)


def z_to_plan(z: np.ndarray, vt: VehicleType, t0_s: float) -> RatePlan:
    """Decision vector to a plan, with exactly the rates the NLP's model used."""
    n = len(z) // 3
    w, dv = vt.turn_rate_max_rps, vt.v_max_mps - vt.v_min_mps
    d, q, s = z[:n], z[n : 2 * n], np.maximum(z[2 * n :], 0.0)
    tau = s * T_SCALE_S
    omega = d * w * T_SCALE_S / (tau + TAU_EPS_S)
    return RatePlan(
        t0_s,
        tuple(float(o) for o in np.clip(omega, -w, w)),
        tuple(float(vt.v_min_mps + b * dv) for b in q),
        tuple(float(t) for t in tau),
    )


def check_end(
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


def solve_default_nlp(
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
    global ipopt_solves
    solver = default_nlp(problem)
    lbx, ubx = _default_bounds()
    lbg, ubg = _constraint_bounds(problem)
    P = nlp_params(state, center, vt, extra, circ)
    best: tuple[RatePlan | None, float, str] = (None, math.inf, "no start converged")
    for z0 in starts:
        if problem != 2:
            plan0 = z_to_plan(z0, vt, t0_s)
            good0, _ = check_end(problem, plan0.final_state(state, vt), center, extra, circ)
            f0 = plan0.duration_s / T_SCALE_S
            if good0 and f0 < best[1]:
                best = (plan0, f0, "start kept: the NLP found nothing faster")
        ipopt_solves += 1
        res = solver(x0=np.clip(z0, lbx, ubx), p=P, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        plan = z_to_plan(np.asarray(res["x"]).ravel(), vt, t0_s)
        good, msg = check_end(problem, plan.final_state(state, vt), center, extra, circ)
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


def check_formulation(formulation: str) -> None:
    if formulation not in FORMULATIONS:
        raise ValueError(f"unknown formulation {formulation!r}; choose from {FORMULATIONS}")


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
        v = lag_response(v, vb, vt.alpha_v, tau, MATH_OPS)
    return total


def shift_plan(plan: RatePlan, t_s: float, remaining_s: float) -> list[tuple[float, float, float]]:
    """The part of ``plan`` still to fly at ``t_s``, stretched to ``remaining_s``."""
    rest = plan.after(t_s)
    pieces = list(zip(rest.omega_rps, rest.v_bar_mps, rest.tau_s, strict=True))
    if not pieces:
        pieces = [(0.0, plan.v_bar_mps[-1], remaining_s)]
    total = sum(p[2] for p in pieces)
    if total > 0:
        pieces = [(om, vb, tau * remaining_s / total) for om, vb, tau in pieces]
    return pieces
