"""An independent fine reference for the planners' tests: multiple shooting of model (1) with
heading-rate control, N intervals of RK4, free final time, solved by IPOPT from two geometric
starts (turn left / right toward the target at full rate, then straight at v_max)."""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from planners.model import TYPE1, TYPE2, State, VehicleType


@functools.cache
def _reference_solver(n: int) -> ca.Function:
    X = ca.SX.sym("X", 4, n + 1)  # x_km, y_km, theta, v/100
    W = ca.SX.sym("W", n)  # heading rate / w_max
    Q = ca.SX.sym("Q", n)  # v_bar / 100
    T = ca.SX.sym("T")  # final time / 100 s
    P = ca.SX.sym("P", 9)  # x0, y0, th0, v0 (scaled), tx, ty (km), alpha_v, w, unused

    def f(s, wr, vb):
        v = s[3] * 100.0
        return ca.vertcat(
            v * ca.cos(s[2]) / 1000.0, v * ca.sin(s[2]) / 1000.0, wr * P[7], P[6] * (vb - s[3])
        )

    h = T * 100.0 / n
    g = [X[:, 0] - P[0:4]]
    for k in range(n):
        s = X[:, k]
        k1 = f(s, W[k], Q[k])
        k2 = f(s + 0.5 * h * k1, W[k], Q[k])
        k3 = f(s + 0.5 * h * k2, W[k], Q[k])
        k4 = f(s + h * k3, W[k], Q[k])
        g.append(X[:, k + 1] - (s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)))
    g.append(X[0:2, n] - P[4:6])
    nlp = {
        "x": ca.vertcat(ca.vec(X), W, Q, T),
        "p": P,
        "f": T,
        "g": ca.vertcat(*g),
    }
    opts = {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": 0,
        "ipopt.tol": 1e-10,
        "ipopt.max_iter": 1000,
    }
    return ca.nlpsol("reference", "ipopt", nlp, opts)


def reference_min_time(
    state: State, target: tuple[float, float], vt: VehicleType, n: int = 240
) -> float:
    """Minimum time of Problem 1 by fine multiple shooting (best of two starts)."""
    solver = _reference_solver(n)
    w = vt.turn_rate_max_rps
    P = [
        state.x_m / 1000,
        state.y_m / 1000,
        state.theta_rad,
        state.speed_mps / 100,
        target[0] / 1000,
        target[1] / 1000,
        vt.alpha_v,
        w,
        0.0,
    ]
    nx = 4 * (n + 1)
    lbx = np.concatenate(
        [np.full(nx, -np.inf), -np.ones(n), np.full(n, vt.v_min_mps / 100), [1e-3]]
    )
    ubx = np.concatenate([np.full(nx, np.inf), np.ones(n), np.full(n, vt.v_max_mps / 100), [100.0]])
    best = math.inf
    for turn in (1.0, -1.0):
        x0 = _geometric_start(state, target, vt, turn, n)
        res = solver(x0=x0, p=P, lbx=lbx, ubx=ubx, lbg=0, ubg=0)
        if solver.stats()["success"]:
            best = min(best, float(res["f"]) * 100.0)
    return best


def _geometric_start(state, target, vt, turn, n):
    """Turn on side ``turn`` at full rate until facing the target, then straight, at v_max."""
    w, v = vt.turn_rate_max_rps, vt.v_max_mps
    # crude forward simulation to find the duration
    dt = 0.05
    x, y, th = state.x_m, state.y_m, state.theta_rad
    t = 0.0
    traj = [(0.0, x, y, th, 1.0)]
    while True:
        bearing = math.atan2(target[1] - y, target[0] - x)
        err = (bearing - th + math.pi) % (2 * math.pi) - math.pi
        dist = math.hypot(target[0] - x, target[1] - y)
        if dist < v * dt or t > 2000:
            break
        rate = turn if (turn * err > 0.02 or abs(err) > 3.0) else err / (w * 1.0)
        rate = max(-1.0, min(1.0, rate))
        th += rate * w * dt
        x += v * math.cos(th) * dt
        y += v * math.sin(th) * dt
        t += dt
        traj.append((t, x, y, th, rate))
    traj = np.array(traj)
    T = traj[-1, 0]
    ts = np.linspace(0.0, T, n + 1)
    X = np.vstack(
        [
            np.interp(ts, traj[:, 0], traj[:, 1]) / 1000,
            np.interp(ts, traj[:, 0], traj[:, 2]) / 1000,
            np.interp(ts, traj[:, 0], traj[:, 3]),
            np.full(n + 1, v / 100),
        ]
    )
    X[3, 0] = state.speed_mps / 100
    W = np.interp(ts[:-1], traj[:, 0], traj[:, 4])
    Q = np.full(n, v / 100)
    return np.concatenate([X.T.ravel(), W, Q, [T / 100]])


def pose_target_pairs(n: int, seed: int, d_min_m: float, d_max_m: float):
    """Seeded (state, target, type) pairs: the vehicle at the origin on a uniform heading and
    speed, the target ``d_min_m``-``d_max_m`` away at a uniform bearing, types alternating."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        d, b = rng.uniform(d_min_m, d_max_m), rng.uniform(-math.pi, math.pi)
        state = State(0.0, 0.0, rng.uniform(-math.pi, math.pi), rng.uniform(121.0, 148.0))
        out.append((state, (d * math.cos(b), d * math.sin(b)), (TYPE1, TYPE2)[k % 2]))
    return out
