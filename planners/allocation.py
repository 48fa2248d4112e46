"""Dynamic vehicle allocation, Section III-C steps 1-6 of the paper.

Step (i) of Section IV, the minimum time of every vehicle to every target (Problem 1), is
:func:`min_time_matrix`: per vehicle (one task each, handed to the ``map``-like callable the
caller provides, e.g. a process pool) the closed-form extremal for all targets at once, and the
CPTD NLP for the pairs it does not settle. Steps 3-6 (step (ii)) are :func:`allocate`, pure
bookkeeping on that matrix."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from planners import cptd
from planners.model import State, VehicleType

MapFn = Callable[[Callable, Iterable], Iterable]


@dataclass(frozen=True)
class VehicleNow:
    """A vehicle as the allocator sees it: id, type and current state of model (1)."""

    vehicle: int
    vtype: VehicleType
    state: State


@dataclass(frozen=True)
class TargetNow:
    target: int
    x_m: float
    y_m: float
    required: int


@dataclass(frozen=True)
class Assignment:
    """A target assigned to its cooperating vehicles; ``time_s`` is the group's arrival time
    from now (the slowest member's minimum time, by the paper's theorem)."""

    target: int
    vehicles: tuple[int, ...]
    time_s: float
    member_times_s: tuple[float, ...]

    @property
    def slowest(self) -> int:
        """The member whose minimum time is the group's."""
        return self.vehicles[int(np.argmax(self.member_times_s))]


@dataclass(frozen=True)
class Allocation:
    assignments: tuple[Assignment, ...]
    loiter: tuple[tuple[int, int], ...]  # (vehicle, target): allocated, not cooperating
    unallocated: tuple[int, ...]


Pieces = tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]  # omega, v_bar, tau


def min_time_rows(
    vehicles: Sequence[VehicleNow],
    targets_xy: np.ndarray,
    formulation: str = "default",
    with_plans: bool = False,
    ipopt: bool = True,
):
    """Problem 1 times of some vehicles to every target (inf where no solution was found):
    the closed form for all pairs of each vehicle type at once, the NLP where it does not
    settle a pair. With ``with_plans``, also the minimum-time plans' pieces (omega, v_bar,
    tau tuples; None where unknown or for the paper's formulation), so that a decision reuses
    them instead of solving Problem 1 again. ``ipopt`` False: the pairs the closed form does not
    settle without IPOPT (Newton, or a verified feasible plan: ``solve_problem1``)."""
    times = np.full((len(vehicles), len(targets_xy)), np.inf)
    plans = np.full(times.shape, None, dtype=object)
    if formulation == "paper":
        for i, v in enumerate(vehicles):
            for j, (x, y) in enumerate(targets_xy):
                sol = cptd.solve_problem1(v.state, (x, y), v.vtype, "paper")
                times[i, j] = sol.time_s if sol.ok else np.inf
        return (times, plans) if with_plans else times
    for vtype in {v.vtype for v in vehicles}:
        rows = [i for i, v in enumerate(vehicles) if v.vtype == vtype]
        st = np.array([vehicles[i].state.as_array() for i in rows])
        cf = cptd.closed_form_min_time(
            st[:, 0:1], st[:, 1:2], st[:, 2:3], st[:, 3:4],
            targets_xy[None, :, 0], targets_xy[None, :, 1], vtype,
        )  # fmt: skip
        times[rows] = np.where(cf.valid, cf.time_s, np.inf)
        if with_plans:
            w, vmin, vmax = vtype.turn_rate_max_rps, vtype.v_min_mps, vtype.v_max_mps
            r_at, j_at = np.nonzero(cf.valid)
            # plain floats by tolist (numpy's scalars one by one cost more than the closed form
            # itself at 30 x 40)
            at = (r_at, j_at)
            columns = [np.asarray(rows)[r_at], j_at, cf.turn[at] * w, cf.tau0_s[at],
                       cf.tau1_s[at], cf.tau2_s[at]]  # fmt: skip
            for i, j, om, t0, t1, t2 in zip(*(c.tolist() for c in columns), strict=True):
                plans[i, j] = ((om, om, 0.0), (vmin, vmax, vmax), (t0, t1, t2))
        for r, j in zip(*np.nonzero(~cf.valid), strict=True):
            i = rows[r]
            sol = cptd.solve_problem1(
                vehicles[i].state, tuple(targets_xy[j]), vtype, use_closed_form=False, ipopt=ipopt
            )
            times[i, j] = sol.time_s if sol.ok else np.inf
            if sol.ok:
                plans[i, j] = (sol.plan.omega_rps, sol.plan.v_bar_mps, sol.plan.tau_s)
    return (times, plans) if with_plans else times


def _rows_task(args: tuple[Sequence[VehicleNow], np.ndarray, str, bool, bool]):
    return min_time_rows(*args)


def min_time_matrix(
    vehicles: Sequence[VehicleNow],
    targets: Sequence[TargetNow],
    map_fn: MapFn = map,
    formulation: str = "default",
    tasks: int = 1,
    with_plans: bool = False,
    ipopt: bool = True,
):
    """Step (i): minimum times, shape (len(vehicles), len(targets)). The vehicles are split
    into ``tasks`` independent tasks for ``map_fn`` (one per worker; every vehicle's row is
    independent of the others'). With ``with_plans``: (times, plans), the plans' pieces as
    :func:`min_time_rows` gives them."""
    if not vehicles or not targets:
        empty = np.zeros((len(vehicles), len(targets)))
        return (empty, np.full(empty.shape, None, dtype=object)) if with_plans else empty
    xy = np.array([[t.x_m, t.y_m] for t in targets], dtype=float)
    tasks = max(1, min(tasks, len(vehicles)))
    chunks = [list(vehicles[k::tasks]) for k in range(tasks)]
    rows = list(map_fn(_rows_task, [(c, xy, formulation, with_plans, ipopt) for c in chunks]))
    out = np.empty((len(vehicles), len(targets)))
    plans = np.full(out.shape, None, dtype=object)
    for k, block in enumerate(rows):
        if with_plans:
            out[k::tasks], plans[k::tasks] = block
        else:
            out[k::tasks] = block
    return (out, plans) if with_plans else out


def allocate(
    times: np.ndarray, vehicle_ids: Sequence[int], targets: Sequence[TargetNow]
) -> Allocation:
    """Steps 2-6 on the minimum-time matrix (rows: vehicles, columns: targets).

    Ties break by the lower target id, then the lower vehicle id, so the result is
    deterministic."""
    veh = list(range(len(vehicle_ids)))
    tgt = list(range(len(targets)))
    assignments: list[Assignment] = []
    loiter: list[tuple[int, int]] = []
    while veh and tgt:
        # Step 6 (and the same rule before the first assignment): with fewer vehicles left than
        # the smallest m_j, each remaining vehicle loiters at the target it reaches first;
        # otherwise targets needing more vehicles than remain leave the current list.
        feasible = [j for j in tgt if targets[j].required <= len(veh)]
        if not feasible:
            for i in veh:
                reachable = [j for j in tgt if np.isfinite(times[i, j])]
                if reachable:
                    j = min(reachable, key=lambda j: (times[i, j], targets[j].target))
                    loiter.append((vehicle_ids[i], targets[j].target))
            break
        tgt = feasible
        # Steps 3-4: for each target the m_j earliest vehicles and the largest of their times;
        # the target that can be engaged first wins.
        best = None
        for j in sorted(tgt, key=lambda j: targets[j].target):
            m = targets[j].required
            order = sorted(veh, key=lambda i: (times[i, j], vehicle_ids[i]))[:m]
            t_group = max(times[i, j] for i in order)
            if np.isfinite(t_group) and (best is None or t_group < best[0]):
                best = (t_group, j, order)
        if best is None:
            break
        t_group, j, members = best
        members = sorted(members, key=lambda i: vehicle_ids[i])
        assignments.append(
            Assignment(
                targets[j].target,
                tuple(vehicle_ids[i] for i in members),
                float(t_group),
                tuple(float(times[i, j]) for i in members),
            )
        )
        # Step 5
        veh = [i for i in veh if i not in members]
        tgt.remove(j)
    loitering = {v for v, _ in loiter}
    assigned = {v for a in assignments for v in a.vehicles}
    unallocated = tuple(
        vehicle_ids[i] for i in range(len(vehicle_ids))
        if vehicle_ids[i] not in loitering and vehicle_ids[i] not in assigned
    )  # fmt: skip
    return Allocation(tuple(assignments), tuple(loiter), unallocated)
