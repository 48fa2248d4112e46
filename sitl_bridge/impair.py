"""What a real link does to what it carries: delay (latency), jitter, loss, duplication,
reordering. One :class:`Impairment` for both links (it imports nothing of pymavlink):

- ``mavlink``: applied on the receiving side of each direction to every datagram, which still
  crosses the real socket (so lockstep knows it arrived);
- ``direct``: applied to each vehicle's telemetry sample on its way to the planner side and to
  each batch of setpoints on its way to the vehicles
  (:class:`sitl_bridge.link.DirectLink`).

Then :class:`Impairment` decides when, how often, and whether an item is handed on, in simulated
time. Seeded from the scenario seed (one generator a direction: 0 toward the vehicles, 1 toward
the planner side), so an impaired run repeats exactly.

``--impair loss=P,dup=P,reorder=P,delay=S,jitter=S``: each item is lost with probability
``loss``; otherwise handed on after ``delay`` plus a uniform ``0..jitter`` seconds of simulated
time, a second time (after another ``0..jitter + 0.01`` s) with probability ``dup``, and with
probability ``reorder`` held back a further 0.02-0.1 s so that later items overtake it.
``--latency-s S`` is ``delay=S``."""

from __future__ import annotations

import heapq
import itertools
import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

# each setting's range (low, high, what): RunSpec's bounds of ``impair.*`` too
LIMITS: dict[str, tuple[float, float, str]] = {
    "loss": (0.0, 1.0, "a probability"),
    "dup": (0.0, 1.0, "a probability"),
    "reorder": (0.0, 1.0, "a probability"),
    "delay": (0.0, 10.0, "seconds"),
    "jitter": (0.0, 10.0, "seconds"),
}


@dataclass(frozen=True)
class ImpairSpec:
    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0

    @classmethod
    def parse(cls, text: str) -> ImpairSpec:
        """``loss=P,dup=P,reorder=P,delay=S,jitter=S`` (any subset)."""
        values: dict[str, float] = {}
        for part in (p for p in text.split(",") if p.strip()):
            key, sep, val = part.partition("=")
            key = key.strip()
            if not sep or key not in cls.__dataclass_fields__:
                raise ValueError(f"--impair: {part!r}: expected one of loss, dup, reorder, delay, "
                                 "jitter as KEY=VALUE")  # fmt: skip
            try:
                x = float(val)
            except ValueError:
                raise ValueError(f"--impair: {key}: not a number: {val!r}") from None
            low, high, what = LIMITS[key]
            if not (math.isfinite(x) and low <= x <= high):
                raise ValueError(f"--impair: {key}: {what} in {low:g}..{high:g}, got {val}")
            values[key] = x
        return cls(**values)

    @classmethod
    def of(cls, impair: ImpairSpec | str | None, latency_s: float = 0.0) -> ImpairSpec | None:
        """What a link does to what it carries: ``impair`` (a spec, its text or None) with
        ``latency_s`` added to its delay; None where that does nothing."""
        spec = cls.parse(impair) if isinstance(impair, str) else (impair or cls())
        if latency_s:
            spec = replace(spec, delay=spec.delay + latency_s)
        return spec if spec.active else None

    @property
    def active(self) -> bool:
        return any((self.loss, self.dup, self.reorder, self.delay, self.jitter))

    def __str__(self) -> str:
        return ",".join(f"{k}={getattr(self, k):g}" for k in self.__dataclass_fields__)


class Impairment:
    """A queue of items (datagrams, telemetry samples, setpoint batches) due at simulated
    times; ``direction``: 0 toward the vehicles, 1 toward the planner side."""

    def __init__(self, spec: ImpairSpec, seed: int, direction: int) -> None:
        self.spec = spec
        import numpy as np  # here: RunSpec imports this module, and stays light to import

        self._rng = np.random.default_rng([seed, 0x11A, direction])
        self._queue: list[tuple[float, int, Any]] = []
        self._order = itertools.count()
        self.lost = self.duplicated = self.reordered = 0
        # a pure delay keeps the order: a FIFO, no heap, no draws
        self._fifo: deque[tuple[float, Any]] | None = None
        if not (spec.loss or spec.dup or spec.reorder or spec.jitter):
            self._fifo = deque()

    def push(self, item: Any, now_s: float) -> None:
        if self._fifo is not None:
            self._fifo.append((now_s + self.spec.delay, item))
            return
        s, rng = self.spec, self._rng
        if s.loss and rng.random() < s.loss:
            self.lost += 1
            return
        at = now_s + s.delay + (rng.uniform(0.0, s.jitter) if s.jitter else 0.0)
        if s.reorder and rng.random() < s.reorder:
            self.reordered += 1
            at += rng.uniform(0.02, 0.1)
        heapq.heappush(self._queue, (at, next(self._order), item))
        if s.dup and rng.random() < s.dup:
            self.duplicated += 1
            again = at + rng.uniform(0.0, s.jitter + 0.01)
            heapq.heappush(self._queue, (again, next(self._order), item))

    def due(self, now_s: float) -> list[Any]:
        out = []
        if self._fifo is not None:
            f = self._fifo
            while f and f[0][0] <= now_s + 1e-9:
                out.append(f.popleft()[1])
            return out
        q = self._queue
        while q and q[0][0] <= now_s + 1e-9:
            out.append(heapq.heappop(q)[2])
        return out

    def __len__(self) -> int:
        return len(self._queue) + (len(self._fifo) if self._fifo is not None else 0)


def impairment_counts(
    to_vehicles: Impairment | None, to_planner: Impairment | None
) -> dict[str, int]:
    """The impairment's counts, each direction (0 without one)."""
    out = {}
    for side, imp in (("to_vehicles", to_vehicles), ("to_planner", to_planner)):
        out[f"{side}_lost"] = 0 if imp is None else imp.lost
        out[f"{side}_duplicated"] = 0 if imp is None else imp.duplicated
        out[f"{side}_reordered"] = 0 if imp is None else imp.reordered
    return out
