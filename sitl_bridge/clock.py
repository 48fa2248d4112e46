"""The one scheduler of every composition (``run``, ``serve``, ``plan``): lockstep, or the wall
clock at a factor.

- Lockstep (``factor`` None): simulated time advances as fast as the step's work allows; the
  links' own lockstep makes sure what was sent has crossed before it does (``run``'s default).
- Wall clock at ``factor``: simulated time ``t`` is due at ``start + t / factor`` of wall time.
  :meth:`Clock.wait_until` waits for it, reading input meanwhile (``serve`` answers
  commands while it waits; ``plan`` hears telemetry), or sleeping when there is nothing to
  read (``run --realtime``). :meth:`Clock.now_s` is the simulated time the wall clock says
  (``plan``'s clock, which has no world of its own)."""

from __future__ import annotations

import time
from collections.abc import Callable

POLL_S = 0.05  # the longest wait between two reads of the sockets while waiting


class Clock:
    def __init__(self, factor: float | None = None) -> None:
        self.factor = factor
        self.start()

    @property
    def lockstep(self) -> bool:
        return self.factor is None

    def start(self) -> None:
        """Simulated time 0 is now (wall clock)."""
        self.wall0 = time.monotonic()

    def now_s(self) -> float:
        """The simulated time the wall clock says (lockstep: the wall time since start)."""
        return (time.monotonic() - self.wall0) * (self.factor or 1.0)

    def wait_until(self, t_s: float, poll: Callable[[float], None] | None = None) -> None:
        """Wall clock: return at simulated time ``t_s``; meanwhile call ``poll(timeout_s)``
        again and again (it waits at most that long for input, then reads it: ``serve``
        answers commands while it waits, ``plan`` hears telemetry; at most :data:`POLL_S`), or
        just sleep without a ``poll``. Lockstep: at once."""
        if self.factor is None:
            return
        due = self.wall0 + t_s / self.factor
        if poll is None:
            lag = due - time.monotonic()
            if lag > 0:
                time.sleep(lag)
            return
        while (left := due - time.monotonic()) > 0:
            poll(min(left, POLL_S))
