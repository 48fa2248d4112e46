"""The abstract engagement model that allocation policies are scored in, and the schedules in it.

A *schedule* (a plan) is an ordered list of engagements ``(target, group)``. Each vehicle flies
its engagements in the list's order. The model (docs/planners.md, "The engagement model"):

* a vehicle is *free* from ``free_s`` on, at a pose (x, y, heading); a group engages its target
  at ``T = max over members (free_s + leg)``: the slowest member's free time plus its
  Problem 1 time (the paper's theorem: the group arrives together at the slowest member's
  time); the others wait at the target;
* a vehicle's first leg is the minimum-time matrix of step (i) (Problem 1 from its state now,
  exact for model (1)); after an engagement it is at the target, heading as it arrived (the
  final heading of that leg), at v_max, and its next legs are the minimum-time paths of model
  (1) at v_max: a full-rate turn and a straight line (Dubins' shortest path to a point, in
  closed form; a slower, tighter turn that could shorten a leg to a target nearly behind is not
  explored, so these legs are upper bounds of Problem 1, exact when the turn at v_max is
  optimal);
* a vehicle without a further engagement waits where it is; the total time is the last
  engagement's T (the makespan).

Three ways to make a schedule: :func:`greedy_plan` (the paper's steps 2-6, re-run over the free
vehicles at every engagement, in this model), :func:`optimal_plan` (exhaustive branch and
bound), :func:`improve` (local search from a schedule). :func:`first_wave` turns a schedule into
the allocation a decision commits now: the groups whose members are all free and whose
engagement is each member's first; a free vehicle whose first engagement waits for a busy one
loiters at that target.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planners.allocation import Allocation, Assignment, TargetNow, VehicleNow, allocate
from planners.model import VehicleType
from planners.records import ALLOCATION_POLICIES

TWO_PI = 2.0 * math.pi

Plan = tuple[tuple[int, tuple[int, ...]], ...]  # (target index, member vehicle indices)


def dubins_leg(
    x_m: float,
    y_m: float,
    theta_rad: float,
    speed_mps: float,
    rate_rps: float,
    tx: float,
    ty: float,
) -> tuple[float, float]:
    """Shortest time and final heading from a pose at constant speed, turning at most at
    ``rate_rps``, to a point (free final heading): a turn on the better side, then straight.
    Of the two turning circles at most one can hold the point (they touch only at the pose),
    so one side always reaches it."""
    if math.hypot(tx - x_m, ty - y_m) < 1e-6:
        return 0.0, theta_rad  # already there
    r = speed_mps / rate_rps
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    best_t, best_h = math.inf, theta_rad
    for side in (1.0, -1.0):  # 1: counter-clockwise (left), -1: clockwise
        ex = tx - (x_m - side * r * s)
        ey = ty - (y_m + side * r * c)
        dc = math.hypot(ex, ey)
        if dc < r:
            continue
        beta = math.atan2(ey, ex) + side * math.asin(r / dc) if dc > 0 else theta_rad
        arc = (side * (beta - theta_rad)) % TWO_PI
        t = (r * arc + math.sqrt(max(dc * dc - r * r, 0.0))) / speed_mps
        if t < best_t:
            best_t, best_h = t, beta
    return best_t, best_h


@dataclass(frozen=True)
class ModelVehicle:
    """A vehicle in the model: free from ``free_s`` on, at a pose. Its first legs (to every
    target) are ``first_s`` with arrival headings ``first_heading_rad``."""

    vehicle: int
    vtype: VehicleType
    free_s: float
    first_s: tuple[float, ...]
    first_heading_rad: tuple[float, ...]


class Model:
    """The engagement model of one decision: vehicles (free now or later) and open targets."""

    def __init__(self, vehicles: Sequence[ModelVehicle], targets: Sequence[TargetNow]) -> None:
        self.vehicles = tuple(vehicles)
        self.targets = tuple(targets)
        self.n = len(self.vehicles)
        self.free = [v.free_s for v in self.vehicles]
        self.first = [list(v.first_s) for v in self.vehicles]
        self.first_h = [list(v.first_heading_rad) for v in self.vehicles]
        self.xy = [(t.x_m, t.y_m) for t in self.targets]
        self.required = [t.required for t in self.targets]
        self._speed = [v.vtype.v_max_mps for v in self.vehicles]
        self._rate = [v.vtype.turn_rate_max_rps for v in self.vehicles]
        self._legs: dict[tuple[int, int, float, int], tuple[float, float]] = {}
        self.evaluations = 0

    def leg(self, i: int, at: int, heading: float, j: int) -> tuple[float, float]:
        """Time and arrival heading of vehicle ``i`` from target ``at`` (index; -1: its first
        leg) arriving there with ``heading``, to target ``j``."""
        if at < 0:
            return self.first[i][j], self.first_h[i][j]
        key = (i, at, heading, j)
        out = self._legs.get(key)
        if out is None:
            x, y = self.xy[at]
            tx, ty = self.xy[j]
            out = dubins_leg(x, y, heading, self._speed[i], self._rate[i], tx, ty)
            self._legs[key] = out
        return out

    def times(self, plan: Plan) -> list[float]:
        """The engagement time T of every engagement of ``plan``."""
        self.evaluations += 1
        free = list(self.free)
        at = [-1] * self.n
        head = [0.0] * self.n
        out = []
        leg = self.leg
        for j, members in plan:
            arr = [leg(i, at[i], head[i], j) for i in members]
            t = max(free[i] + a[0] for i, a in zip(members, arr, strict=True))
            for i, a in zip(members, arr, strict=True):
                free[i], at[i], head[i] = t, j, a[1]
            out.append(t)
        return out

    def score(self, plan: Plan) -> tuple[float, float]:
        """(total time, sum of engagement times): the makespan, then the sum to break ties."""
        ts = self.times(plan)
        return (max(ts), sum(ts)) if ts else (0.0, 0.0)

    def total_s(self, plan: Plan) -> float:
        return self.score(plan)[0]


def model_from_matrix(
    times: np.ndarray,
    headings_rad: np.ndarray,
    vehicles: Sequence[tuple[int, VehicleType]],
    targets: Sequence[TargetNow],
    busy: Sequence[tuple[int, VehicleType, float, float, float, float]] = (),
) -> Model:
    """The model of a decision: the free vehicles (``vehicles``: id and type, free now) with
    step (i)'s matrix and the arrival headings of its paths, plus the ``busy`` ones (id, type,
    free in s, x_m, y_m, heading_rad: at their target when their engagement is due), whose
    first legs are the model's legs at v_max."""
    out = [
        ModelVehicle(vid, vt, 0.0, tuple(map(float, times[r])), tuple(map(float, headings_rad[r])))
        for r, (vid, vt) in enumerate(vehicles)
    ]
    for vid, vt, free_s, x, y, h in busy:
        legs = [
            dubins_leg(x, y, h, vt.v_max_mps, vt.turn_rate_max_rps, t.x_m, t.y_m) for t in targets
        ]
        out.append(
            ModelVehicle(vid, vt, free_s, tuple(a for a, _ in legs), tuple(b for _, b in legs))
        )
    return Model(out, targets)


def arrival_headings(
    vehicles: Sequence[VehicleNow],
    pieces: np.ndarray,
    times: np.ndarray,
    targets: Sequence[TargetNow],
) -> np.ndarray:
    """Arrival headings of step (i)'s minimum-time paths (rows: ``vehicles``, columns:
    ``targets``): the initial heading plus the heading change of the plan's pieces (omega,
    v_bar, tau), as :func:`planners.allocation.min_time_matrix` gives them; where no plan is
    known, the bearing from the start to the target."""
    out = np.empty(times.shape)
    for i, v in enumerate(vehicles):
        st = v.state
        for j, tgt in enumerate(targets):
            p = pieces[i, j]
            if p is not None:
                out[i, j] = st.theta_rad + sum(w * tau for w, tau in zip(p[0], p[2], strict=True))
            else:
                out[i, j] = math.atan2(tgt.y_m - st.y_m, tgt.x_m - st.x_m)
    return out


class Deadline:
    """A point in this process's CPU time (``time.process_time``) after which a search stops
    and keeps its best so far; calling it says whether that point has passed (and remembers
    it: ``hit``)."""

    def __init__(self, at_s: float) -> None:
        self.at_s = at_s
        self.hit = False

    def __call__(self) -> bool:
        if not self.hit and time.process_time() >= self.at_s:
            self.hit = True
        return self.hit


def _never() -> bool:
    return False


# --------------------------------------------------------------------------- the greedy


def greedy_plan(model: Model) -> Plan:
    """The paper's steps 2-6 in the model: at the start and after every engagement (in the
    order of their times), :func:`planners.allocation.allocate` over the free vehicles' legs
    from where they are; the groups it assigns are committed; the rest wait."""
    n, targets = model.n, model.targets
    free = list(model.free)
    at = [-1] * n
    head = [0.0] * n
    busy_until = list(model.free)
    open_t = set(range(len(targets)))
    pending: list[tuple[float, int, int, tuple[int, ...]]] = []  # (T, seq, target, members)
    plan: list[tuple[int, tuple[int, ...]]] = []
    committed: set[int] = set()
    t_now = min(model.free, default=0.0)  # now: the free vehicles' time
    while open_t or pending:
        idle = [i for i in range(n) if i not in committed and busy_until[i] <= t_now + 1e-9]
        cols = sorted(open_t, key=lambda j: targets[j].target)
        if idle and cols:
            times = np.array([[model.leg(i, at[i], head[i], j)[0] for j in cols] for i in idle])
            alloc = allocate(times, idle, [targets[j] for j in cols])
            by_id = {targets[j].target: j for j in cols}
            for a in alloc.assignments:
                j = by_id[a.target]
                legs = [model.leg(i, at[i], head[i], j) for i in a.vehicles]
                t = max(free[i] + lg[0] for i, lg in zip(a.vehicles, legs, strict=True))
                for i, lg in zip(a.vehicles, legs, strict=True):
                    free[i], at[i], head[i] = t, j, lg[1]
                    committed.add(i)
                heapq.heappush(pending, (t, len(plan), j, a.vehicles))
                plan.append((j, a.vehicles))
                open_t.discard(j)
        waiting = [busy_until[i] for i in range(n) if busy_until[i] > t_now + 1e-9]
        if not pending and not waiting:
            break  # nothing more can be engaged
        if pending and (not waiting or pending[0][0] <= min(waiting)):
            t, _, j, members = heapq.heappop(pending)
            for i in members:
                committed.discard(i)
                busy_until[i] = t
            t_now = max(t_now, t)
        else:
            t_now = min(waiting)
    return tuple(plan)


# --------------------------------------------------------------------------- exhaustive


def optimal_plan(
    model: Model, bound_s: float = math.inf, node_limit: int | None = None
) -> tuple[float, Plan] | None:
    """The schedule of least total time by branch and bound (None if none beats
    ``bound_s``, or when ``node_limit`` nodes were not enough: then the answer is not known).
    Engagements are generated in non-decreasing time, so each schedule appears once; the bound
    of a node is, for every open target, the m_j-th earliest arrival of any vehicle there."""
    n, req = model.n, model.required
    n_t = len(req)
    best: list = [bound_s, None]
    nodes = [0]
    combos = {m: _combinations(n, m) for m in set(req)}

    def search(free, at, head, remaining, t_last, makespan, plan) -> bool:
        nodes[0] += 1
        if node_limit is not None and nodes[0] > node_limit:
            return False
        if not remaining:
            if makespan < best[0] - 1e-9:
                best[0], best[1] = makespan, tuple(plan)
            return True
        arrivals = {}
        for j in remaining:
            arr = [free[i] + model.leg(i, at[i], head[i], j)[0] for i in range(n)]
            if sorted(arr)[req[j] - 1] >= best[0] - 1e-9:
                return True
            arrivals[j] = arr
        options = []
        for j in remaining:
            arr = arrivals[j]
            for g in combos[req[j]]:
                t = max(arr[i] for i in g)
                if t >= t_last - 1e-9 and t < best[0] - 1e-9:
                    options.append((t, j, g))
        options.sort()
        for t, j, g in options:
            if t >= best[0] - 1e-9:
                break
            nf, na, nh = list(free), list(at), list(head)
            for i in g:
                _, h = model.leg(i, at[i], head[i], j)
                nf[i], na[i], nh[i] = t, j, h
            plan.append((j, g))
            ok = search(nf, na, nh, remaining - {j}, t, max(makespan, t), plan)
            plan.pop()
            if not ok:
                return False
        return True

    complete = search(list(model.free), [-1] * n, [0.0] * n, frozenset(range(n_t)), -math.inf,
                      0.0, [])  # fmt: skip
    if not complete or best[1] is None:
        return None
    return best[0], best[1]


def _combinations(n: int, m: int) -> list[tuple[int, ...]]:
    import itertools

    return list(itertools.combinations(range(n), m))


# --------------------------------------------------------------------------- local search


def _critical(model: Model, plan: Plan, ts: list[float]) -> list[int]:
    """Indices of the engagements that set the total time: the last one, then backwards the
    engagement that freed its slowest member, and so on."""
    if not plan:
        return []
    prev_of: list[dict[int, int]] = []
    last: dict[int, int] = {}
    for k, (_, members) in enumerate(plan):
        prev_of.append({i: last.get(i, -1) for i in members})
        for i in members:
            last[i] = k
    k = max(range(len(plan)), key=lambda e: ts[e])
    chain = []
    seen = set()
    while k >= 0 and k not in seen:
        seen.add(k)
        chain.append(k)
        # the member whose previous engagement ends latest is the binding one (ties: any)
        prevs = [p for p in prev_of[k].values() if p >= 0]
        k = max(prevs, key=lambda e: ts[e]) if prevs else -1
    return chain


def _neighbours(model: Model, plan: Plan, ts: list[float]):
    """Moves around the engagements that set the total time: replace a member by another
    vehicle, swap members with another engagement, move the engagement in the order."""
    n = model.n
    chain = _critical(model, plan, ts)
    for k in chain:
        j, members = plan[k]
        for pos in range(len(members)):
            for o in range(n):
                if o in members:
                    continue
                g = tuple(sorted((*members[:pos], o, *members[pos + 1 :])))
                yield (*plan[:k], (j, g), *plan[k + 1 :])
        for q in range(len(plan)):
            if q == k:
                continue
            rest = plan[:k] + plan[k + 1 :]
            yield (*rest[:q], plan[k], *rest[q:])
        for q, (j2, m2) in enumerate(plan):
            if q == k:
                continue
            for pos, i in enumerate(members):
                if i in m2:
                    continue
                for pos2, o in enumerate(m2):
                    if o in members:
                        continue
                    g1 = tuple(sorted((*members[:pos], o, *members[pos + 1 :])))
                    g2 = tuple(sorted((*m2[:pos2], i, *m2[pos2 + 1 :])))
                    new = list(plan)
                    new[k], new[q] = (j, g1), (j2, g2)
                    yield tuple(new)


def improve(
    model: Model, plan: Plan, max_evaluations: int, deadline: Deadline | None = None
) -> Plan:
    """Local search from ``plan``: the first neighbour that lowers (total time, sum of times)
    is taken, until none does, ``max_evaluations`` schedules were scored or the ``deadline``
    passed. Never worse than ``plan`` in the model, deterministic without a deadline."""
    late = deadline if deadline is not None else _never
    if not plan:
        return plan
    best = plan
    best_ts = model.times(best)
    best_score = (max(best_ts), sum(best_ts))
    evals = 1
    while evals < max_evaluations:
        for cand in _neighbours(model, best, best_ts):
            evals += 1
            ts = model.times(cand)
            score = (max(ts), sum(ts))
            if score[0] < best_score[0] - 1e-9 or (
                score[0] <= best_score[0] + 1e-9 and score[1] < best_score[1] - 1e-6
            ):
                best, best_ts, best_score = cand, ts, score
                break
            if evals >= max_evaluations or late():
                return best
        else:
            return best
    return best


# --------------------------------------------------------------------------- target orders


class _Serial:
    """Schedules made from an order of the targets (a serial schedule-generation scheme): each
    target in turn gets the m_j vehicles that can be there first (free time plus leg, ties by
    the lower index); the states after every step are kept, so that an order that differs from
    the last one only after position k is decoded from step k on."""

    def __init__(self, model: Model) -> None:
        self.model = model
        self.steps = 0  # target placements made (each costs one leg per vehicle)
        self._order: list[int] = []
        self._states: list[tuple[list[float], list[int], list[float]]] = [
            (list(model.free), [-1] * model.n, [0.0] * model.n)
        ]
        self._groups: list[tuple[int, ...]] = []
        self._times: list[float] = []

    def decode(self, order: Sequence[int]) -> tuple[Plan, list[float]]:
        m = self.model
        k = 0
        while k < min(len(order), len(self._order)) and order[k] == self._order[k]:
            k += 1
        del self._states[k + 1 :], self._groups[k:], self._times[k:]
        self._order = list(order[:k])
        free, at, head = (list(a) for a in self._states[k])
        leg, n = m.leg, m.n
        for j in order[k:]:
            self.steps += 1
            need = m.required[j]
            legs = [leg(i, at[i], head[i], j) for i in range(n)]
            arr = sorted((free[i] + legs[i][0], i) for i in range(n))
            t = arr[need - 1][0]
            group = tuple(sorted(i for _, i in arr[:need]))
            for i in group:
                free[i], at[i], head[i] = t, j, legs[i][1]
            self._order.append(j)
            self._groups.append(group)
            self._times.append(t)
            self._states.append((list(free), list(at), list(head)))
        plan = tuple(zip(self._order, self._groups, strict=True))
        return plan, list(self._times)


def branch_orders(
    model: Model, bound_s: float, max_steps: int, deadline: Deadline | None = None
) -> tuple[Plan | None, bool]:
    """Depth-first branch and bound over target orders decoded by the serial scheme (children
    tried earliest engagement first; a branch is cut as soon as an engagement is as late as the
    best total so far). Returns the best schedule under ``bound_s`` (None if none was found)
    and whether the search finished within ``max_steps`` placements (then no order does
    better; ``deadline``: stop when it has passed, too)."""
    n, req, leg = model.n, model.required, model.leg
    late = deadline if deadline is not None else _never
    best: list = [bound_s, math.inf, None]
    steps = [0]

    first = [[model.first[i][j] for i in range(n)] for j in range(len(req))]
    rng = range(n)

    def place(state, j):
        free, at, head = state
        col = first[j]
        arr = sorted(
            (free[i] + (col[i] if at[i] < 0 else leg(i, at[i], head[i], j)[0]), i) for i in rng
        )
        t = arr[req[j] - 1][0]
        group = tuple(sorted(i for _, i in arr[: req[j]]))
        return t, group, None

    def dfs(state, remaining, makespan, total, plan) -> bool:
        if not remaining:
            if makespan < best[0] - 1e-9 or (makespan <= best[0] + 1e-9 and total < best[1]):
                best[0], best[1], best[2] = makespan, total, tuple(plan)
            return True
        children = []
        for j in remaining:
            steps[0] += 1
            t, group, legs = place(state, j)
            if max(makespan, t) < best[0] - 1e-9:
                children.append((t, j, group, legs))
        if steps[0] > max_steps or late():
            return False
        children.sort(key=lambda c: (c[0], c[1]))
        for t, j, group, _ in children:
            if max(makespan, t) >= best[0] - 1e-9:
                continue
            free, at, head = (list(a) for a in state)
            for i in group:
                free[i], at[i], head[i] = t, j, leg(i, at[i], head[i], j)[1]
            plan.append((j, group))
            ok = dfs((free, at, head), [r for r in remaining if r != j], max(makespan, t),
                     total + t, plan)  # fmt: skip
            plan.pop()
            if not ok:
                return False
        return True

    done = dfs((list(model.free), [-1] * n, [0.0] * n), list(range(len(req))), 0.0, 0.0, [])
    return best[2], done


def search_orders(
    model: Model, start: Sequence[int], max_steps: int, deadline: Deadline | None = None
) -> Plan:
    """Local search over target orders, decoded by the serial scheme: move one target to
    another place in the order, the first move that lowers (total time, sum of times) is taken,
    until none does, ``max_steps`` target placements were made or the ``deadline`` passed.
    Deterministic without a deadline."""
    late = deadline if deadline is not None else _never
    serial = _Serial(model)
    order = list(start)
    plan, ts = serial.decode(order)
    best = (max(ts), sum(ts)) if ts else (0.0, 0.0)
    n_t = len(order)
    improved = True
    while improved and serial.steps < max_steps:
        improved = False
        for a in range(n_t):
            for b in range(n_t):
                if a == b or b == a - 1:
                    continue
                cand = list(order)
                cand.insert(b, cand.pop(a))
                # decode from the first changed place (the cache keeps the common prefix)
                p, ts = serial.decode(cand)
                score = (max(ts), sum(ts))
                if score[0] < best[0] - 1e-9 or (
                    score[0] <= best[0] + 1e-9 and score[1] < best[1] - 1e-6
                ):
                    order, plan, best, improved = cand, p, score, True
                    break
                if serial.steps >= max_steps or late():
                    break
            if improved or serial.steps >= max_steps or late():
                break
    serial.decode(order)
    return plan


# --------------------------------------------------------------------------- a decision


def first_wave(model: Model, plan: Plan, free_now: Sequence[int]) -> Allocation:
    """What a decision commits of ``plan``: every engagement that is the first of each of its
    members, all free now (vehicle indices ``free_now``), as assignments (``time_s`` from
    now: the model's T); a free vehicle whose first engagement is not committed loiters at
    that target; a free vehicle with no engagement loiters at the open target it reaches
    first."""
    ts = model.times(plan)
    free = set(free_now)
    first_of: dict[int, int] = {}
    for k, (_, members) in enumerate(plan):
        for i in members:
            first_of.setdefault(i, k)
    assignments, loiter = [], []
    for k, (j, members) in enumerate(plan):
        if all(i in free and first_of[i] == k for i in members):
            member_times = tuple(model.first[i][j] for i in members)
            vids = tuple(model.vehicles[i].vehicle for i in members)
            order = sorted(range(len(vids)), key=lambda q: vids[q])
            assignments.append(
                Assignment(
                    model.targets[j].target,
                    tuple(vids[q] for q in order),
                    float(ts[k]),
                    tuple(member_times[q] for q in order),
                )
            )
    committed = {v for a in assignments for v in a.vehicles}
    unallocated = []
    for i in sorted(free, key=lambda i: model.vehicles[i].vehicle):
        vid = model.vehicles[i].vehicle
        if vid in committed:
            continue
        if i in first_of:
            loiter.append((vid, model.targets[plan[first_of[i]][0]].target))
            continue
        reach = [j for j in range(len(model.targets)) if math.isfinite(model.first[i][j])]
        if reach:
            j = min(reach, key=lambda j: (model.first[i][j], model.targets[j].target))
            loiter.append((vid, model.targets[j].target))
        else:
            unallocated.append(vid)
    return Allocation(tuple(assignments), tuple(loiter), tuple(unallocated))


# --------------------------------------------------------------------------- the policy

POLICIES = ALLOCATION_POLICIES
# The search's budget, in legs evaluated (one vehicle's time to one target): this many per
# vehicle-target pair of the decision, and never fewer than MIN_LEGS (what 10 x 15 gets).
# Measured times: docs/planners.md (benchmarks/bench_allocation.py --decisions).
LEGS_PER_PAIR = 20
MIN_LEGS = 3000
# The policy's time budget (issue 19: 10 ms at 10 x 15, 100 ms at 30 x 40, one core), CPU time
# of the whole decision of the policy from step (i)'s matrix on (the model, the greedy, the
# search, the first wave): this much per vehicle-target pair (10 ms at 10 x 15, 80 ms at
# 30 x 40), never less than MIN_BUDGET_S. The legs budget above ends the search first on an
# unloaded core (measured: docs/planners.md); the deadline is the guard that makes the bound
# hold by construction: past it the search stops and keeps its best so far, which is never
# worse than the greedy in the model (the greedy is made first).
BUDGET_S_PER_PAIR = 0.010 / 150
MIN_BUDGET_S = 0.010
# The search stops at this share of the budget: the rest is kept for what follows the last
# check (one placement or one schedule scored, the first wave) and for step (i)'s arrival
# headings, made before the policy is called.
DEADLINE_SHARE = 0.85


def budget_s(n_vehicles: int, n_targets: int) -> float:
    """The policy's CPU-time budget for a decision over this many vehicles and open targets."""
    return max(MIN_BUDGET_S, BUDGET_S_PER_PAIR * n_vehicles * n_targets)


def _key(model: Model, plan: Plan) -> tuple[float, float, float]:
    """Schedules compare by targets covered (more first), then total time, then sum of
    times."""
    if not plan:
        return (0.0, 0.0, 0.0)
    ts = model.times(plan)
    return (-float(len(plan)), max(ts), sum(ts))


def search_plan(
    model: Model,
    legs_budget: int | None = None,
    seeds: Sequence[Plan] = (),
    deadline: Deadline | None = None,
) -> Plan:
    """The schedule-search policy's schedule: the paper's greedy in the model, then branch and
    bound over target orders (pruned by the best total so far), then local search over orders
    and over groups (swap and move members) while the budget lasts; the best of them in the
    model, so never worse than the greedy there (nor than any of the ``seeds``, schedules of
    this model, such as the rest of the last decision's). Deterministic: the budget counts
    legs, not seconds, unless the ``deadline`` (CPU time) passes first; then each stage stops
    and the best so far is kept (the greedy's at worst)."""
    late = deadline if deadline is not None else _never
    greedy = greedy_plan(model)
    n, n_t = model.n, len(model.targets)
    if n == 0 or n_t == 0:
        return greedy
    if legs_budget is None:
        legs_budget = max(LEGS_PER_PAIR * n * n_t, MIN_LEGS)
    best, best_key = greedy, _key(model, greedy)
    cols = [j for j in range(n_t) if model.required[j] <= n]
    if len(cols) < n_t:
        return best  # a target no group of the model can serve: the greedy's rules decide
    for seed in seeds:
        if _key(model, seed) < best_key:
            best, best_key = seed, _key(model, seed)
    if late():
        return best
    steps = max(legs_budget // n, 2 * n_t)
    bound = best_key[1] + 1e-6 if -best_key[0] == n_t else math.inf
    found, _done = branch_orders(model, bound, int(0.6 * steps), deadline)
    if found is not None and _key(model, found) < best_key:
        best, best_key = found, _key(model, found)
    if not late():
        order = [j for j, _ in (found or greedy)]
        cand = search_orders(model, order + [j for j in cols if j not in order],
                             int(0.25 * steps), deadline)  # fmt: skip
        if _key(model, cand) < best_key:
            best, best_key = cand, _key(model, cand)
    if late():
        return best if not math.isinf(best_key[1]) else greedy
    members = sum(model.required)
    polished = improve(model, best, max(1, int(0.15 * legs_budget) // max(1, members)), deadline)
    if _key(model, polished) < best_key:
        best = polished
    if math.isinf(_key(model, best)[1]):
        return greedy
    return best


class ScheduleSearch:
    """The schedule-search policy with its memory: the rest of the last decision's schedule
    (by vehicle and target ids) is a candidate at the next decision, so that re-deciding never
    loses a schedule already found (in the model, the rest scores no worse than it did).
    ``budget_s``: the CPU-time budget of a decision (None: :func:`budget_s` of its size;
    ``math.inf``: none, the legs budget alone, bit-for-bit repeatable whatever the load);
    ``decisions`` and ``deadline_hits`` count the decisions and those the deadline cut."""

    def __init__(self, legs_budget: int | None = None, budget_s: float | None = None) -> None:
        self.legs_budget = legs_budget
        self.budget_s = budget_s
        self.last: tuple[tuple[int, tuple[int, ...]], ...] = ()
        self.decisions = 0
        self.deadline_hits = 0

    def _seed(self, model: Model) -> Plan | None:
        col = {t.target: j for j, t in enumerate(model.targets)}
        row = {v.vehicle: i for i, v in enumerate(model.vehicles)}
        plan = []
        for target, vids in self.last:
            if target not in col:
                continue  # engaged, or under way
            if any(v not in row for v in vids) or len(vids) != model.required[col[target]]:
                return None
            plan.append((col[target], tuple(sorted(row[v] for v in vids))))
        if sorted(j for j, _ in plan) != list(range(len(model.targets))):
            return None  # a target re-opened or a vehicle lost: the old schedule does not fit
        return tuple(plan)

    def deadline(self, n_vehicles: int, n_targets: int, start_s: float | None = None) -> Deadline:
        """The deadline of a decision that started at ``start_s`` (CPU time; None: now)."""
        start = time.process_time() if start_s is None else start_s
        budget = budget_s(n_vehicles, n_targets) if self.budget_s is None else self.budget_s
        return Deadline(start + DEADLINE_SHARE * budget)

    def plan(self, model: Model, deadline: Deadline | None = None) -> Plan:
        """The schedule of this decision (``deadline``: None, the budget's from now)."""
        if deadline is None:
            deadline = self.deadline(model.n, len(model.targets))
        seed = self._seed(model)
        plan = search_plan(model, self.legs_budget, () if seed is None else (seed,), deadline)
        self.decisions += 1
        self.deadline_hits += deadline.hit
        self.last = tuple(
            (model.targets[j].target, tuple(model.vehicles[i].vehicle for i in members))
            for j, members in plan
        )
        return plan


def allocate_by_search(
    times: np.ndarray,
    headings_rad: np.ndarray,
    vehicles: Sequence[tuple[int, VehicleType]],
    targets: Sequence[TargetNow],
    busy: Sequence[tuple[int, VehicleType, float, float, float, float]] = (),
    legs_budget: int | None = None,
    memory: ScheduleSearch | None = None,
) -> Allocation:
    """A decision of the schedule-search policy over the free ``vehicles`` (step (i)'s
    ``times`` and arrival headings) and the ``busy`` ones (see :func:`model_from_matrix`):
    the first wave of :func:`search_plan`'s schedule. The same record as
    :func:`planners.allocation.allocate` returns. With ``memory``, the rest of its last
    schedule is a candidate too (and this one is remembered). The CPU-time budget
    (:func:`budget_s`, or the memory's) counts from this call."""
    start = time.process_time()
    if memory is None:
        memory = ScheduleSearch(legs_budget)
    deadline = memory.deadline(len(vehicles) + len(busy), len(targets), start)
    model = model_from_matrix(times, headings_rad, vehicles, targets, busy)
    plan = memory.plan(model, deadline)
    return first_wave(model, plan, range(len(vehicles)))
