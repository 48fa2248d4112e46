"""The paper's formulation of Problems 1-3 (Section V-B, Table IV's defaults).

Piecewise-constant heading and speed commands (theta_bar_j, v_bar_j), j = 1..n_p, each held for
T/n_p, simulated with the step T/(n_p p); initial sigma = [0.148 km/s, 0 deg] (the heading
command equal to the initial heading) and initial dt = 0.3 s. The lags are integrated exactly
over every step (:func:`planners.model.lag_response`) and the position by Simpson's rule on the
exact heading and speed profiles (RK4 on the lags diverges at these steps). Constraint (3) is
imposed where it binds, at the start of every piece (|theta_dot| decays inside a piece), and (2)
by bounding v_bar; the terminal constraint (7) is imposed component-wise (x, y), which has the
same solutions but a non-degenerate gradient. With theta_bar constant over a piece the turn-rate
limit caps each piece's heading change near turn_rate_max / alpha_theta (20 deg for Type 1), so
this formulation cannot turn a vehicle around.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from planners.model import CommandPlan, State, VehicleType, lag_response
from planners.nlp import (
    CASADI_OPS,
    IPOPT_OPTS,
    N_PARAMS,
    T_SCALE_S,
    nlp_params,
    terminal_residuals,
)


@functools.cache
def paper_nlp(problem: int, n_p: int, p: int) -> ca.Function:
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
                th_s = lag_response(th, theta_bar, at, frac * dt, CASADI_OPS)
                v_s = lag_response(v, vb, av, frac * dt, CASADI_OPS)
                rate = at * (theta_bar - th_s)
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
    g = terminal_residuals(problem, x, y, th, P) + g_rate
    f = energy / T_SCALE_S if problem == 2 else Ts
    nlp = {"x": decision, "p": P, "f": f, "g": ca.vertcat(*g)}
    return ca.nlpsol(f"paper_p{problem}_{n_p}_{p}", "ipopt", nlp, IPOPT_OPTS)


def solve_paper(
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
    solver = paper_nlp(problem, n_p, p)
    P = nlp_params(state, center, vt, extra, circ)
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
