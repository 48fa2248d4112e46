"""Newton's method on the KKT system of the default formulation's NLP (:mod:`planners.nlp`),
vectorised over many instances: the fast path of Problems 2 and 3 once an extremal family has
given a start near the answer.

The CasADi functions (gradient, constraints, Jacobian, Hessian of the Lagrangian) are the IPOPT
solver's own expressions, evaluated for all instances in one ``map`` call per iteration. The
bounds are handled by an active set: the heading change at +-(w_max x duration) (full turn rate)
and the speed command at v_min or v_max; a step that meets an inactive bound stops there and
makes it active, and at a stationary point an active bound whose multiplier has the wrong sign
is released. An answer is reported ``ok`` only when it satisfies the NLP's optimality
conditions: stationarity and feasibility to tight tolerances, every active bound's multiplier of
the right sign, and a positive semi-definite Hessian of the Lagrangian on the null space of the
active constraints. A proximal (Levenberg) term, shrinking at every step, keeps the first steps
from a rough start short.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from planners.nlp import N_PIECES, _default_expressions

N_Z = 3 * N_PIECES
NEWTON_ITERS = 25
STAT_TOL = 1e-7  # stationarity of the Lagrangian (objective in units of 100 s)
FEAS_TOL = 1e-7  # terminal residuals in km (0.1 mm) and duration in units of 100 s
SIGN_TOL = 1e-4  # multipliers of active bounds may be this far on the wrong side (objective
# units: 100 s; a bound this weakly held moves the energy by far less than 0.1 %)
RHO0 = 0.3  # proximal term on the first step, shrinking each step (Levenberg)
RHO_DECAY = 0.3
MIN_S = 1e-4  # the shortest piece (0.01 s): a piece that would be shorter is held there


@functools.cache
def _kkt_function(problem: int = 2) -> ca.Function:
    """(z, P, lambda) -> objective gradient, constraints, their Jacobian and the Hessian of the
    Lagrangian of the default NLP of ``problem`` (the IPOPT solver's own expressions)."""
    z, P, f, g, _ = _default_expressions(problem)
    c = ca.vertcat(*g)
    lam = ca.SX.sym("lam", c.shape[0])
    hess = ca.hessian(f + ca.dot(lam, c), z)[0]
    return ca.Function(
        f"p{problem}_kkt", [z, P, lam], [ca.gradient(f, z), c, ca.jacobian(c, z), hess, f]
    )


@functools.cache
def _kkt_mapped(problem: int, n: int) -> ca.Function:
    return _kkt_function(problem).map(n)


def _evaluate(problem: int, Z: np.ndarray, Pm: np.ndarray, lam: np.ndarray):
    """All KKT parts for K problems at once: arrays with K first."""
    k = Z.shape[0]
    fn = _kkt_function(problem) if k == 1 else _kkt_mapped(problem, k)
    gf, c, jac, hess, f = fn(Z.T, Pm.T, lam.T)
    gf = np.asarray(gf).T
    c = np.asarray(c).T
    jac = np.asarray(jac).reshape(-1, N_Z, k, order="F").transpose(2, 0, 1)
    hess = np.asarray(hess).reshape(N_Z, N_Z, k, order="F").transpose(2, 0, 1)
    return gf, c, jac, hess, np.asarray(f).ravel()


def _linear_rows(rate_act: np.ndarray, q_act: np.ndarray, Z: np.ndarray, s_act: np.ndarray):
    """Active bounds as linear equality rows A z = b (inactive rows masked): rate rows
    d_j - rate_act_j s_j = 0, speed rows q_j = q_act_j."""
    k, n = Z.shape[0], N_PIECES
    A = np.zeros((k, 3 * n, N_Z))
    b = np.zeros((k, 3 * n))
    for j in range(n):
        A[:, j, j] = 1.0
        A[:, j, 2 * n + j] = -rate_act[:, j]
        A[:, n + j, n + j] = 1.0
        b[:, n + j] = np.clip(q_act[:, j], 0.0, 1.0)
        A[:, 2 * n + j, 2 * n + j] = 1.0
        b[:, 2 * n + j] = MIN_S
    mask = np.concatenate([rate_act != 0, q_act >= 0, s_act], axis=1)
    return A * mask[..., None], b * mask, mask


def newton_kkt(
    Z0: np.ndarray, Pm: np.ndarray, rate_act: np.ndarray, q_act: np.ndarray, problem: int = 2
):
    """Vectorised Newton iteration on the KKT system of the default NLP of ``problem`` (2 or 3)
    for K instances (rows), with an active set of bounds (``rate_act`` -1/0/+1 per piece: the
    heading change at -s, free, +s; ``q_act`` -1 free, 0 or 1 the speed command at v_min or v_max),
    updated as bounds are hit or their multipliers come out with the wrong sign. Returns
    (z, objective, ok) with ok where every first- and second-order condition holds."""
    k, n = Z0.shape[0], N_PIECES
    nc = 3 if problem == 2 else 2
    Z = Z0.copy()
    rate_act, q_act = rate_act.astype(float).copy(), q_act.astype(float).copy()
    lam = np.zeros((k, nc))
    done = np.zeros(k, dtype=bool)
    dead = np.zeros(k, dtype=bool)
    releases = np.zeros(k, dtype=int)
    m = N_Z + nc + 3 * n
    s_act = np.zeros((k, n), dtype=bool)
    eye = np.eye(m)
    nu = np.zeros((k, 3 * n))
    f = np.full(k, np.inf)
    hess = np.zeros((k, N_Z, N_Z))
    jac = np.zeros((k, nc, N_Z))
    first = True
    for it in range(NEWTON_ITERS):
        live = np.flatnonzero(~done & ~dead)
        if live.size == 0:
            break
        gf, c, jac_l, hess_l, f_l = _evaluate(problem, Z[live], Pm[live], lam[live])
        A, b, mask = _linear_rows(rate_act[live], q_act[live], Z[live], s_act[live])
        if first:  # least-squares multipliers at the start, so the first Hessian is sensible
            first = False
            G = np.concatenate([jac_l, A], axis=1)  # (k, nc + 2n, N_Z)
            mult = np.stack(
                [np.linalg.lstsq(Gk.T, -g, rcond=None)[0] for Gk, g in zip(G, gf, strict=True)]
            )
            lam[live], nu[live] = mult[:, :nc], mult[:, nc:] * mask
            gf, c, jac_l, hess_l, f_l = _evaluate(problem, Z[live], Pm[live], lam[live])
        jac[live], hess[live], f[live] = jac_l, hess_l, f_l
        K = np.zeros((live.size, m, m))
        K[:, :N_Z, :N_Z] = hess_l + max(RHO0 * RHO_DECAY**it, 1e-9) * np.eye(N_Z)
        K[:, N_Z : N_Z + nc, :N_Z] = jac_l
        K[:, :N_Z, N_Z : N_Z + nc] = jac_l.transpose(0, 2, 1)
        K[:, N_Z + nc :, :N_Z] = A
        K[:, :N_Z, N_Z + nc :] = A.transpose(0, 2, 1)
        off = ~mask
        K[:, N_Z + nc :, :] *= mask[..., None]
        K[:, :, N_Z + nc :] *= mask[:, None, :]
        K[:, N_Z + nc :, N_Z + nc :] += off[:, :, None] * eye[N_Z + nc :, N_Z + nc :]
        Zl = Z[live]
        rhs = -np.concatenate([gf, c, (np.einsum("kij,kj->ki", A, Zl) - b) * mask], axis=1)
        # stationarity and feasibility at the current point, with the current multipliers
        stat = gf + np.einsum("kij,ki->kj", jac_l, lam[live])
        stat += np.einsum("kij,ki->kj", A, nu[live] * mask)
        conv = (np.abs(stat).max(axis=1) < STAT_TOL) & (np.abs(c).max(axis=1) < FEAS_TOL)
        conv &= np.abs(rhs[:, N_Z + nc :]).max(axis=1) < FEAS_TOL
        try:
            sol = np.linalg.solve(K, rhs[..., None])[..., 0]
        except np.linalg.LinAlgError:
            sol = np.stack(
                [np.linalg.lstsq(Kk, r, rcond=None)[0] for Kk, r in zip(K, rhs, strict=True)]
            )
        dz = sol[:, :N_Z]
        new_lam, new_nu = sol[:, N_Z : N_Z + nc], sol[:, N_Z + nc :] * mask
        for a, i in enumerate(live):
            if conv[a]:
                wrong = _wrong_signs(nu[i], rate_act[i], q_act[i], s_act[i])
                if wrong is None:
                    done[i] = True
                    continue
                if releases[i] >= 4:
                    dead[i] = True
                    continue
                releases[i] += 1
                if wrong < n:
                    rate_act[i, wrong] = 0.0
                elif wrong < 2 * n:
                    q_act[i, wrong - n] = -1.0
                else:
                    s_act[i, wrong - 2 * n] = False
                continue
            if not np.all(np.isfinite(dz[a])):
                dead[i] = True
                continue
            alpha, block = _step_length(Zl[a], dz[a], rate_act[i], q_act[i], s_act[i])
            alpha = min(alpha, 0.5 / max(np.abs(dz[a]).max(), 1e-300))  # damp long steps
            if alpha < 1e-12 and block is None:
                dead[i] = True
                continue
            z = Zl[a] + alpha * dz[a]
            lam[i] += alpha * (new_lam[a] - lam[i])
            nu[i] += alpha * (new_nu[a] - nu[i])
            if block is not None:  # the bound that stopped the step becomes active
                kind, j, val = block
                if kind == "q":
                    q_act[i, j] = val
                elif kind == "rate":
                    rate_act[i, j] = val
                else:  # a piece shrinks to MIN_S: its duration's lower bound is active
                    s_act[i, j] = True
            d, q = z[:n], z[n : 2 * n]
            for j in range(n):
                if rate_act[i, j] != 0:
                    d[j] = rate_act[i, j] * z[2 * n + j]
                if q_act[i, j] >= 0:
                    q[j] = q_act[i, j]
                if s_act[i, j]:
                    z[2 * n + j] = MIN_S
                    if rate_act[i, j] != 0:
                        d[j] = rate_act[i, j] * MIN_S
            Z[i] = z
    ok = done & _second_order_ok(hess, jac, rate_act, q_act, s_act)
    return Z, f, ok


def _step_length(z, dz, rate_act, q_act, s_act):
    """Largest step in [0, 1] keeping the inactive bounds, and the bound that blocks it:
    ('q', piece, 0 or 1), ('rate', piece, -1 or +1) or ('s', piece, 0)."""
    n = N_PIECES
    d, q, s = z[:n], z[n : 2 * n], z[2 * n :]
    dd, dq, ds = dz[:n], dz[n : 2 * n], dz[2 * n :]
    alpha, block = 1.0, None
    for j in range(n):
        if q_act[j] < 0:
            for bound, sign in ((0.0, -1.0), (1.0, 1.0)):
                if sign * dq[j] > 0:
                    a = (bound - q[j]) / dq[j]
                    if a < alpha:
                        alpha, block = max(a, 0.0), ("q", j, bound)
        if rate_act[j] == 0:
            for sign in (1.0, -1.0):  # sign * d <= s
                rate = sign * dd[j] - ds[j]
                if rate > 0:
                    a = (s[j] - sign * d[j]) / rate
                    if a < alpha:
                        alpha, block = max(a, 0.0), ("rate", j, sign)
        if ds[j] < 0 and not s_act[j]:
            a = (s[j] - MIN_S) / -ds[j]
            if a < alpha:
                alpha, block = max(a, 0.0), ("s", j, 0.0)
    return alpha, block


def _wrong_signs(
    nu: np.ndarray, rate_act: np.ndarray, q_act: np.ndarray, s_act: np.ndarray
) -> int | None:
    """Index of the active bound whose multiplier is most on the wrong side, or None.

    With the rows d - rate_act s = 0 and q = q_act and the Lagrangian f + lam c + nu (A z - b),
    the inequality (3) |d| <= s needs nu * rate_act >= 0, and the speed bounds need nu <= 0 at
    v_min (q = 0) and nu >= 0 at v_max (q = 1); a duration at its lower bound needs nu <= 0."""
    n = N_PIECES
    viol = np.zeros(3 * n)
    viol[:n] = np.where(rate_act != 0, -nu[:n] * rate_act, 0.0)
    viol[n : 2 * n] = np.where(q_act >= 0, -nu[n : 2 * n] * (2.0 * q_act - 1.0), 0.0)
    viol[2 * n :] = np.where(s_act, nu[2 * n :], 0.0)
    worst = int(np.argmax(viol))
    return worst if viol[worst] > SIGN_TOL else None


def _second_order_ok(hess, jac, rate_act, q_act, s_act) -> np.ndarray:
    """The Hessian of the Lagrangian is positive semi-definite on the null space of the active
    constraints (the second-order necessary condition; flat directions are pieces that can
    trade time with identical controls)."""
    k, n = hess.shape[0], N_PIECES
    out = np.zeros(k, dtype=bool)
    for i in range(k):
        rows = [jac[i]]
        for j in range(n):
            if rate_act[i, j] != 0:
                r = np.zeros(N_Z)
                r[j], r[2 * n + j] = 1.0, -rate_act[i, j]
                rows.append(r[None])
            if q_act[i, j] >= 0:
                r = np.zeros(N_Z)
                r[n + j] = 1.0
                rows.append(r[None])
            if s_act[i, j]:
                r = np.zeros(N_Z)
                r[2 * n + j] = 1.0
                rows.append(r[None])
        C = np.concatenate(rows)
        _, sv, vt = np.linalg.svd(C)
        rank = int(np.sum(sv > 1e-10 * max(sv.max(), 1.0)))
        null = vt[rank:].T
        if null.shape[1] == 0:
            out[i] = True
            continue
        red = null.T @ hess[i] @ null
        scale = max(1.0, np.abs(red).max())
        out[i] = np.linalg.eigvalsh(0.5 * (red + red.T)).min() >= -1e-7 * scale
    return out


def _split_to_n(pieces: list[tuple[float, float, float]]) -> list[tuple[float, float, float]]:
    """Exactly N_PIECES pieces of positive duration: drop empty ones, split the longest."""
    pieces = [p for p in pieces if p[2] > 1e-6]
    while len(pieces) > N_PIECES:  # merge the two shortest neighbours' time into one
        k = min(range(len(pieces) - 1), key=lambda i: pieces[i][2] + pieces[i + 1][2])
        (o1, v1, t1), (o2, v2, t2) = pieces[k], pieces[k + 1]
        tt = t1 + t2
        pieces[k : k + 2] = [((o1 * t1 + o2 * t2) / tt, (v1 * t1 + v2 * t2) / tt, tt)]
    while pieces and len(pieces) < N_PIECES:
        k = max(range(len(pieces)), key=lambda i: pieces[i][2])
        om, vb, tau = pieces[k]
        pieces[k : k + 1] = [(om, vb, 0.5 * tau), (om, vb, 0.5 * tau)]
    return pieces


def _active_from(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = N_PIECES
    d, q, s = z[:n], z[n : 2 * n], z[2 * n :]
    rate = np.where(np.abs(d) >= s * (1 - 1e-9), np.sign(d), 0.0)
    qa = np.where(q <= 1e-12, 0.0, np.where(q >= 1 - 1e-12, 1.0, -1.0))
    return rate, qa
