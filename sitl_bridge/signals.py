"""Signals of a command: SIGINT (Ctrl-C) and SIGTERM end it as an interrupt, counted, so that
one a C extension swallowed (CasADi reports an interrupted solve as a ``RuntimeError``) is
still seen, and the command exits with the status shells expect (130 after SIGINT, 143 after
SIGTERM). Only the standard library."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any

INTERRUPTED_STATUS = 130  # 128 + SIGINT, what shells report for Ctrl-C
TERMINATED_STATUS = 143  # 128 + SIGTERM

_sigints = 0
_last_signal: int | None = None


def _count_signal(signum: int, frame: Any) -> None:
    global _sigints, _last_signal
    _sigints += 1
    _last_signal = signum
    raise KeyboardInterrupt


def watch_signals() -> None:
    """From now on SIGINT (Ctrl-C) and SIGTERM raise :class:`KeyboardInterrupt`, as Python's
    default SIGINT handler does, and are counted: an interrupt that a C extension turned into
    another exception (CasADi reports one as a ``RuntimeError``) is still seen by
    :func:`sigints`, and :func:`stopped_status` tells which came. Only in the main thread, and
    only over Python's default handlers (a caller's own handler stays)."""
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _count_signal)
    if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _count_signal)


def sigints() -> int:
    """How many SIGINTs and SIGTERMs :func:`watch_signals`' handler has seen in this process."""
    return _sigints


@contextlib.contextmanager
def signals_through_solvers() -> Iterator[None]:
    """A ``RuntimeError`` raised in the block after a SIGINT or SIGTERM came (CasADi reports an
    interrupted solve as its own error) becomes the :class:`KeyboardInterrupt` it was; any
    other ``RuntimeError`` passes as it is."""
    before = _sigints
    try:
        yield
    except RuntimeError:
        if _sigints == before:
            raise
        raise KeyboardInterrupt from None


def stopped_status() -> int:
    """The exit status of a command that a signal stopped: 143 after SIGTERM, else 130."""
    return TERMINATED_STATUS if _last_signal == signal.SIGTERM else INTERRUPTED_STATUS


def stopped_by() -> str:
    """What stopped the command, to begin its message: ``stopped by SIGTERM`` or
    ``interrupted`` (Ctrl-C)."""
    return "stopped by SIGTERM" if _last_signal == signal.SIGTERM else "interrupted"


def only_first_signal_raises() -> None:
    """After :func:`watch_signals`: the first SIGINT or SIGTERM raises KeyboardInterrupt (and
    is counted); the later ones only count, so that a second Ctrl-C while ``serve`` closes its
    sockets and prints its summary cannot end it with a traceback. (Not for commands whose
    solvers may swallow the first interrupt.)"""
    if threading.current_thread() is not threading.main_thread():
        return
    raised = []

    def handler(signum: int, frame: object) -> None:
        if raised:
            return  # already ending
        raised.append(signum)
        _count_signal(signum, frame)

    for sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(sig) is _count_signal:
            signal.signal(sig, handler)
