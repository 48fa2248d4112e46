"""One scenario, in lockstep: backend and strategy advance together in simulated time.

Faults are the world's, so they live here: each vehicle's ``fault_probability`` is drawn every
time it arrives above a target (the strategy reports arrivals), and the scenario's ``faults:``
entries fire at their times. All randomness comes from one generator seeded by the scenario
seed, so the same scenario, seed and backend give the same events."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, replace

import numpy as np

from planners import cptd
from planners.allocation import MapFn, TargetNow
from planners.model import BUILTIN_TYPES, VehicleType
from planners.strategy import (
    Arrival,
    AttemptRecord,
    Decision,
    Replan,
    Strategy,
    VehicleSetup,
)
from sitl_bridge.airframes import identified_vehicle_type, load_identified
from sitl_bridge.backends.base import Backend, VehicleInit
from sitl_bridge.safety import ignore_sigint
from sitl_bridge.scenario import Scenario

BACKENDS = ("kinematic", "jsbsim")


@dataclass(frozen=True)
class TrajectoryRow:
    time_s: float
    vehicle: int
    x_m: float
    y_m: float
    altitude_m: float
    heading_deg: float
    speed_mps: float
    state: str
    target: int | None


@dataclass(frozen=True)
class RunResult:
    scenario: str
    backend: str
    seed: int
    attempts: tuple[AttemptRecord, ...]
    faults: tuple[tuple[int, float], ...]
    decisions: tuple[Decision, ...]
    replans: int
    unengaged: tuple[tuple[int, str], ...]
    end_time_s: float
    wall_s: float
    trajectory: tuple[TrajectoryRow, ...]
    targets: tuple[TargetNow, ...]
    starts: tuple[VehicleInit, ...]

    @property
    def all_engaged(self) -> bool:
        return not self.unengaged

    @property
    def total_time_s(self) -> float | None:
        if not self.all_engaged:
            return None
        times = [max(t for _, t in a.arrivals_s) for a in self.attempts if a.engaged]
        return max(times) if times else 0.0

    @property
    def max_decision_compute_s(self) -> float:
        return max((d.compute_s for d in self.decisions), default=0.0)


def make_backend(name: str, scenario: Scenario) -> Backend:
    if name == "kinematic":
        from sitl_bridge.backends.kinematic import KinematicBackend

        return KinematicBackend()
    if name == "jsbsim":
        from sitl_bridge.backends.jsbsim_backend import JSBSimBackend

        return JSBSimBackend(
            origin_lat_deg=scenario.origin.lat_deg, origin_lon_deg=scenario.origin.lon_deg
        )
    raise ValueError(f"unknown backend {name!r}; choose from {BACKENDS}")


def planning_types(scenario: Scenario, backend: str) -> dict[int, VehicleType]:
    """The vehicle type each vehicle's planner uses. On the kinematic backend: the scenario's.
    On JSBSim: the envelope identified for the vehicle's airframe (``aircraft/<airframe>.yaml``)
    over the altitude band the vehicles of its type fly at, unless the scenario file gives that
    type's values (then they are what it asks for)."""
    types: dict[int, VehicleType] = {}
    bands: dict[str, tuple[float, float]] = {}
    for v in scenario.vehicles:
        lo, hi = bands.get(v.type, (v.altitude_m, v.altitude_m))
        bands[v.type] = (min(lo, v.altitude_m), max(hi, v.altitude_m))
    for v in scenario.vehicles:
        vt = scenario.vehicle_type(v)
        if backend == "jsbsim":
            if BUILTIN_TYPES.get(vt.name) == vt:
                vt = identified_vehicle_type(vt.airframe, band_m=bands[v.type])
            elif v.type in scenario.identified_types:
                vt = identified_vehicle_type(vt.airframe, vt.name, band_m=bands[v.type])
        types[v.id] = vt
    return types


def altitude_warnings(scenario: Scenario, backend: str) -> list[str]:
    """On JSBSim: one line per airframe configuration some of whose vehicles fly outside the
    altitude band it was identified over (its envelope is extrapolated there)."""
    if backend != "jsbsim":
        return []
    out: dict[str, list[tuple[int, float]]] = {}
    for v in scenario.vehicles:
        out.setdefault(scenario.vehicle_type(v).airframe, []).append((v.id, v.altitude_m))
    lines = []
    for airframe, vehicles in sorted(out.items()):
        band = [float(a) for a in load_identified(airframe).get("altitudes_m", ())]
        if not band:
            continue
        lo, hi = min(band), max(band)
        outside = [(i, h) for i, h in vehicles if not lo - 50.0 <= h <= hi + 50.0]
        if outside:
            ids = ", ".join(str(i) for i, _ in outside)
            alts = [h for _, h in outside]
            lines.append(
                f"vehicles {ids} fly at {min(alts):g}-{max(alts):g} m, outside the "
                f"{lo:g}-{hi:g} m band aircraft/{airframe}.yaml was identified over (its turn "
                f"envelope is extrapolated there); to identify it there: sitl-bridge identify "
                f"f16 --altitudes ... --out aircraft/{airframe}.yaml"
            )
    return lines


def _warm_solvers() -> None:
    """Build the CasADi problems once per process, so that decisions do not pay for it."""
    for problem in (1, 2, 3):
        cptd._default_nlp(problem)


@contextmanager
def worker_pool(workers: int | None):
    """A process pool sized to the machine (``workers`` None), or plain map (``workers`` 1)."""
    n = (os.cpu_count() or 1) if workers is None else workers
    if n <= 1:
        yield map, 1
        return
    with ProcessPoolExecutor(max_workers=n, initializer=_worker_start) as pool:
        list(pool.map(_noop, range(4 * n)))  # start the workers before the clock runs
        yield pool.map, n


def _worker_start() -> None:
    ignore_sigint()  # Ctrl-C is the parent's: no traceback from every worker
    _warm_solvers()


def _noop(x: int) -> int:
    return x


def run(
    scenario: Scenario,
    backend: str = "kinematic",
    map_fn: MapFn = map,
    parallel_tasks: int = 1,
    record_every_s: float = 0.5,
    progress: Callable[[float], None] | None = None,
) -> RunResult:
    """Fly one scenario to its end (all targets engaged, the rest unengageable, or
    ``planner.max_time_s``)."""
    wall0 = time.perf_counter()
    _warm_solvers()
    cfg = scenario.planner
    rng = np.random.default_rng(scenario.seed)
    types = planning_types(scenario, backend)
    starts = tuple(
        VehicleInit(v.id, scenario.vehicle_type(v), v.x_m, v.y_m, v.heading_deg, v.speed_mps,
                    v.altitude_m)
        for v in scenario.vehicles
    )  # fmt: skip
    targets = tuple(TargetNow(t.id, t.x_m, t.y_m, t.required) for t in scenario.targets)
    sim = make_backend(backend, scenario)
    sim.reset(starts)
    strategy = Strategy(
        replace(cfg, parallel_tasks=parallel_tasks),
        [VehicleSetup(v.id, types[v.id], v.altitude_m) for v in scenario.vehicles],
        targets,
        map_fn,
    )  # fmt: skip
    fault_p = {v.id: v.fault_probability for v in scenario.vehicles}
    scheduled = sorted((f.time_s, f.vehicle) for f in scenario.faults)
    faults: list[tuple[int, float]] = []
    failed: set[int] = set()

    def fail(vid: int, at_s: float) -> None:
        if vid not in failed:
            sim.fail(vid)
            failed.add(vid)
            faults.append((vid, at_s))

    rows: list[TrajectoryRow] = []
    replans = 0
    next_record = 0.0
    dt = cfg.control_period_s
    t = 0.0
    while True:
        while scheduled and scheduled[0][0] <= t + 1e-9:  # a fault at 0 precedes any decision
            t_fault, vid = scheduled.pop(0)
            fail(vid, t_fault)
        telemetry = sim.telemetry()
        for tm in telemetry:  # lost on the backend's side (e.g. out of fuel on JSBSim)
            if not tm.active and tm.vehicle not in failed:
                failed.add(tm.vehicle)
                faults.append((tm.vehicle, t))
        events = strategy.observe(telemetry, t)
        failed_before = len(failed)
        for ev in events:
            if isinstance(ev, Arrival) and rng.random() < fault_p[ev.vehicle]:
                fail(ev.vehicle, ev.time_s)
        if len(failed) > failed_before:  # the strategy hears of it before its next decision
            telemetry = sim.telemetry()
            events += strategy.observe(telemetry, t)
        out = strategy.act(telemetry, t, events)
        replans += sum(isinstance(ev, Replan) for ev in out.events)
        if t >= next_record - 1e-9 or out.done:
            for tm in telemetry:
                mode, target = strategy.vehicle_mode(tm.vehicle)
                rows.append(
                    TrajectoryRow(
                        t,
                        tm.vehicle,
                        tm.x_m,
                        tm.y_m,
                        tm.altitude_m,
                        tm.heading_deg,
                        tm.speed_mps,
                        mode,
                        target,
                    )
                )
            next_record += record_every_s
        if out.done or t >= cfg.max_time_s:
            break
        sim.apply(out.setpoints)
        sim.advance(dt)
        t = sim.time_s
        if progress is not None:
            progress(t)
    strategy.finish(t)
    unengaged = dict(strategy.unengageable)
    engaged = strategy.engaged_targets
    for tgt in targets:
        if tgt.target not in engaged and tgt.target not in unengaged:
            unengaged[tgt.target] = f"not engaged by max_time_s = {cfg.max_time_s} s"
    return RunResult(
        scenario.name, backend, scenario.seed,
        tuple(sorted(strategy.records, key=lambda a: (a.assigned_at_s, a.target))),
        tuple(faults),
        tuple(strategy.decisions), replans, tuple(sorted(unengaged.items())), t,
        time.perf_counter() - wall0, tuple(rows), targets, starts,
    )  # fmt: skip
