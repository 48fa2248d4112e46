"""The referee: arrivals, spread, miss and engagement judged from ground truth.

The world judges, the planner plans. The referee sees the backend's own positions at every
simulation frame (not the telemetry a link carries) and the planner's tasking (which vehicles it
sent to which target, when, for when), as a test range gets the mission plan; what it decides
is what ``summary.json``, ``trajectory.csv`` and ``batch.csv`` report.

Arrival (the project's definition): a vehicle arrives at a target at the time of its closest
horizontal approach during the pass that comes within ``capture_radius_m``, found on the
straight segment between consecutive frames; its miss is that distance. For an attempt, passes
more than ``early_pass_s`` before the planner's declared arrival time do not count (a vehicle
that starts on its target comes back with the group). An attempt engages its target when every
member has arrived and the spread (latest minus earliest arrival) is within
``simultaneity_tolerance_s``; it fails when a member is lost before arriving, when the planner
gives it up first, when a ground station takes a member (LOITER, RTL) before it arrived, or
when the run ends."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from planners.records import AttemptRecord


@dataclass(frozen=True)
class Pass:
    """A ground-truth closest approach within the capture radius."""

    vehicle: int
    target: int
    time_s: float
    miss_m: float


# One attempt as the referee scored it: the same record the planner keeps of its own view
# (``summary.json``'s engagement rows), so that the two can be set side by side.
Judgement = AttemptRecord


@dataclass
class _Open:
    target: int
    members: tuple[int, ...]
    assigned_at_s: float
    planned_arrival_s: float
    arrivals: dict[int, float] = field(default_factory=dict)
    misses: dict[int, float] = field(default_factory=dict)
    given_up: tuple[float, str] | None = None  # (when, why) the planner closed its attempt


@dataclass(frozen=True)
class RefereeRules:
    capture_radius_m: float
    simultaneity_tolerance_s: float
    early_pass_s: float = 10.0
    # The planner may close an attempt from its telemetry a little before the last member's
    # true closest approach (telemetry is extrapolated over its age): arrivals within this long
    # after the planner gave an attempt up still count.
    release_grace_s: float = 2.0


class Referee:
    """Scores passes and attempts. Driven by the world: :meth:`frames` after every ``advance``
    (returns the new arrivals of attempt members, for the per-arrival fault draws),
    :meth:`lost` when a vehicle is lost; and by the planner's tasking: :meth:`assign` and
    :meth:`given_up`."""

    def __init__(
        self,
        vehicles: Sequence[int],
        targets: Sequence[tuple[int, float, float, int]],
        rules: RefereeRules,
    ) -> None:
        self.rules = rules
        self._ids = list(vehicles)
        self._index = {v: i for i, v in enumerate(self._ids)}
        self._targets = [t[0] for t in targets]
        self._required = {t[0]: t[3] for t in targets}
        self._txy = np.array([[t[1], t[2]] for t in targets], dtype=float).reshape(-1, 2)
        self._last: np.ndarray | None = None  # (vehicles, 2) positions at the last frame
        self._last_t = 0.0
        self._in_pass = np.zeros((len(self._ids), len(self._targets)), dtype=bool)
        self.passes: list[Pass] = []
        self._open: dict[int, _Open] = {}  # target -> attempt in progress
        self.judgements: list[Judgement] = []
        self.engaged: dict[int, float] = {}  # target -> time of its engagement

    # ------------------------------------------------------------------ ground truth
    def start(self, positions: np.ndarray, time_s: float = 0.0) -> None:
        """The positions at the start (vehicles, 2); a vehicle inside a capture radius at the
        start is in a pass already."""
        self._last = np.asarray(positions, dtype=float).copy()
        self._last_t = time_s
        d = np.linalg.norm(self._last[:, None, :] - self._txy[None, :, :], axis=-1)
        self._in_pass = d <= self.rules.capture_radius_m

    def frames(self, track: np.ndarray, t_end_s: float, active: Sequence[bool]) -> list[Pass]:
        """Take in one ``advance``: ``track`` (frames, vehicles, 2) ending at ``t_end_s``.
        Returns the arrivals of attempt members it recorded, in time order."""
        if self._last is None:
            raise RuntimeError("Referee.start() was not called")
        n = track.shape[0]
        if n == 0:
            return []
        self._close_given_up(self._last_t)
        h = (t_end_s - self._last_t) / n
        r = self.rules.capture_radius_m
        if not self._in_pass.any():  # nobody near a target: nothing to look at frame by frame
            reach = r + float(np.max(np.abs(track[-1] - self._last))) * 1.5 + 1.0
            d0 = np.linalg.norm(self._last[:, None, :] - self._txy[None, :, :], axis=-1)
            if d0.size == 0 or float(d0.min()) > reach:
                self._last = track[-1].copy()
                self._last_t = t_end_s
                return []
        pts = np.concatenate([self._last[None], track], axis=0)  # (n+1, V, 2)
        p0 = pts[:-1, :, None, :] - self._txy[None, None, :, :]  # (n, V, T, 2)
        d = (pts[1:] - pts[:-1])[:, :, None, :]  # (n, V, 1, 2)
        seg2 = np.sum(d * d, axis=-1)  # (n, V, 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(seg2 > 0, -np.sum(p0 * d, axis=-1) / seg2, 0.0)
        s = np.clip(s, 0.0, 1.0)
        closest = np.linalg.norm(p0 + s[..., None] * d, axis=-1)  # (n, V, T)
        end_d = np.linalg.norm(pts[1:, :, None, :] - self._txy[None, None], axis=-1)
        found: list[Pass] = []
        live = np.asarray(active, dtype=bool)
        if n and (closest.min(initial=np.inf) <= r or self._in_pass.any()):
            for k in range(n):
                hit = (s[k] < 1.0) & (closest[k] <= r) & ~self._in_pass & live[:, None]
                for vi, ti in zip(*np.nonzero(hit), strict=True):
                    t = self._last_t + (k + float(s[k, vi, ti])) * h
                    found.append(
                        Pass(self._ids[vi], self._targets[ti], t, float(closest[k, vi, ti]))
                    )
                self._in_pass = (self._in_pass | hit) & (end_d[k] <= r)
        self._last = track[-1].copy()
        self._last_t = t_end_s
        found.sort(key=lambda p: (p.time_s, p.vehicle, p.target))
        self.passes.extend(found)
        recorded = [p for p in found if self._record(p)]
        self._close_given_up(t_end_s)
        return recorded

    def _close_given_up(self, t: float) -> None:
        """Attempts the planner gave up more than ``release_grace_s`` before ``t`` have failed."""
        for att in list(self._open.values()):
            if att.given_up and t > att.given_up[0] + self.rules.release_grace_s:
                why = f"the planner gave it up ({att.given_up[1]})"
                self._close(att, att.given_up[0], False, why)

    def _record(self, p: Pass) -> bool:
        att = self._open.get(p.target)
        if att is None or p.vehicle not in att.members or p.vehicle in att.arrivals:
            return False
        if p.time_s < att.planned_arrival_s - self.rules.early_pass_s:
            return False
        if att.given_up and p.time_s > att.given_up[0] + self.rules.release_grace_s:
            return False
        att.arrivals[p.vehicle] = p.time_s
        att.misses[p.vehicle] = p.miss_m
        if len(att.arrivals) == len(att.members):
            spread = max(att.arrivals.values()) - min(att.arrivals.values())
            tol = self.rules.simultaneity_tolerance_s
            ok = spread <= tol
            self._close(att, p.time_s, ok, "" if ok else f"spread {spread:.3f} s above {tol} s")
        return True

    def lost(self, vehicle: int, time_s: float) -> None:
        """``vehicle`` is lost: an open attempt it has not arrived for has failed."""
        for att in list(self._open.values()):
            if vehicle in att.members and vehicle not in att.arrivals:
                self._close(att, time_s, False, f"vehicle {vehicle} lost")

    def taken(self, vehicle: int, time_s: float, mode: str) -> None:
        """A ground station took ``vehicle`` in ``mode`` (LOITER, RTL): the planners release
        it, so an open attempt it has not arrived for has failed, and says why."""
        for att in list(self._open.values()):
            if vehicle in att.members and vehicle not in att.arrivals:
                why = f"a ground station took vehicle {vehicle} in {mode}"
                self._close(att, time_s, False, why)

    # ------------------------------------------------------------------ the planner's tasking
    def assign(
        self, target: int, vehicles: Sequence[int], at_s: float, planned_arrival_s: float
    ) -> None:
        """The planner sent ``vehicles`` to ``target`` at ``at_s`` to arrive together at
        ``planned_arrival_s``."""
        if target in self._open:
            self._close(self._open[target], at_s, False, "the planner re-assigned the target")
        self._open[target] = _Open(target, tuple(vehicles), at_s, planned_arrival_s)

    def given_up(self, target: int, at_s: float, reason: str) -> None:
        """The planner closed its attempt at ``target``; unless the members' arrivals complete it
        within ``release_grace_s``, it has failed."""
        att = self._open.get(target)
        if att is not None and att.given_up is None:
            att.given_up = (at_s, reason)

    def finish(self, time_s: float) -> None:
        for att in list(self._open.values()):
            self._close(att, time_s, False, "the run ended before every member arrived")

    def _close(self, att: _Open, t: float, engaged: bool, reason: str) -> None:
        self.judgements.append(Judgement.judged(att, engaged, reason))
        del self._open[att.target]
        if engaged:
            self.engaged.setdefault(att.target, max(att.arrivals.values()))

    # ------------------------------------------------------------------ without tasking
    def untasked(self) -> list[tuple[int, tuple[Pass, ...]]]:
        """Judged from the passes alone (``serve``, where the planner is someone else's): per
        target, the first set of ``required`` distinct vehicles whose passes lie within the
        tolerance of each other."""
        tol = self.rules.simultaneity_tolerance_s
        out = []
        for j in self._targets:
            ps = [p for p in self.passes if p.target == j]
            need = self._required[j]
            for i, first in enumerate(ps):
                group: dict[int, Pass] = {}
                for p in ps[i:]:
                    if p.time_s - first.time_s > tol:
                        break
                    group.setdefault(p.vehicle, p)
                if len(group) >= need:
                    out.append((j, tuple(sorted(group.values(), key=lambda p: p.time_s))[:need]))
                    break
        return out
