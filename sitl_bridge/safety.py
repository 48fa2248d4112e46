"""Small guards the command line runs before and around flying (no planner, no backend here).

* :func:`read_text_bounded`: read an input file that is a regular file of at most a given size
  (not a FIFO, a terminal or ``/dev/zero``, which would block or grow without bound);
* :func:`check_output_dir`: the output directory can be made and the named files written into
  it, checked before a run flies (it leaves nothing behind);
* :func:`write_files_together` (from :mod:`sitl_bridge.outputs`): several files together;
* :func:`ignore_sigint` and :func:`terminate_pool`: Ctrl-C is the parent's to handle; pool workers
  ignore it and the parent ends them;
* :func:`json_safe`: floats that JSON cannot carry (NaN, infinities) become ``null``.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import stat
import threading
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from sitl_bridge.outputs import OutputError as OutputError  # re-exported: defined there
from sitl_bridge.outputs import write_files_together as write_files_together


def max_workers() -> int:
    """The most worker processes a command starts: 4 per core (more only costs memory)."""
    return 4 * (os.cpu_count() or 1)


# 256 KiB: 250 vehicles and 250 targets take about 50 kB; YAML parsing in Python takes seconds
# a MiB (about 10 s a MiB of flow-style mappings on the 2-core development machine).
MAX_SCENARIO_BYTES = 256 * 1024
INTERRUPTED_STATUS = 130  # 128 + SIGINT, what shells report for Ctrl-C
TERMINATED_STATUS = 143  # 128 + SIGTERM


class InputTooLargeError(OSError):
    """An input file larger than its limit."""


def read_text_bounded(path: str | os.PathLike[str], max_bytes: int = MAX_SCENARIO_BYTES) -> str:
    """The UTF-8 text of the regular file at ``path``; :class:`OSError` (with a one-line
    ``strerror``) when it is not a regular file or is larger than ``max_bytes``, and
    :class:`UnicodeDecodeError` when it is not UTF-8. Opening does not block on a FIFO."""
    fd = os.open(os.fspath(path), os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
            raise OSError(0, f"{kind} (scenario files are regular files)")
        if st.st_size > max_bytes:
            raise InputTooLargeError(0, f"larger than {_size(max_bytes)} ({_size(st.st_size)})")
        chunks = []
        left = max_bytes + 1
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 16))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
        data = b"".join(chunks)
    finally:
        os.close(fd)
    if len(data) > max_bytes:  # it grew while being read
        raise InputTooLargeError(0, f"larger than {_size(max_bytes)}")
    return data.decode("utf-8")


def _size(n: int) -> str:
    if n >= 1024 * 1024:
        return f"{n / (1024 * 1024):.3g} MiB"
    return f"{n / 1024:.3g} KiB" if n >= 1024 else f"{n} bytes"


def _reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def check_output_dir(out_dir: str | os.PathLike[str], files: Iterable[str] = ()) -> None:
    """Check that ``out_dir`` can be made (parents too) and that each of ``files`` (names, may
    hold one ``sub/`` directory level) can be written there, by making the directories and a
    temporary file of the longest name, then removing what it made. :class:`OutputError` with
    a one-line reason naming the path otherwise."""
    text = os.fspath(out_dir)
    if not text.strip():
        raise OutputError(0, "must not be empty")
    out = Path(text)
    files = list(files)
    made: list[Path] = []
    try:
        _check_output_dir(out, files, made)
    except OutputError:
        raise
    except OSError as exc:  # e.g. a name too long, a loop of links
        raise OutputError(0, f"cannot use {exc.filename or out}: {_reason(exc)}") from None
    finally:
        for d in reversed(made):
            with contextlib.suppress(OSError):
                d.rmdir()


def _check_output_dir(out: Path, files: list[str], made: list[Path]) -> None:
    _make_dirs(out, made)
    probe_dirs = {out}
    for name in files:
        target = out / name
        probe_dirs.add(target.parent)
        if target.is_dir():
            raise OutputError(0, f"{target} is a directory (it would be overwritten)")
        if target.parent != out:
            _make_dirs(target.parent, made)
    for d in sorted(probe_dirs):
        names = [Path(n).name for n in files if (out / n).parent == d] or ["probe"]
        longest = max(names, key=len)
        _probe(d / f".{longest}.tmp")


def _make_dirs(path: Path, made: list[Path]) -> None:
    missing = []
    p = path
    while not p.exists():
        if p.is_symlink():  # a dangling link
            raise OutputError(0, f"{p} is a broken symbolic link")
        missing.append(p)
        if p.parent == p:
            break
        p = p.parent
    if p.exists() and not p.is_dir():
        raise OutputError(0, f"{p} exists and is not a directory")
    for d in reversed(missing):
        try:
            d.mkdir()
        except OSError as exc:
            raise OutputError(0, f"cannot create {d}: {_reason(exc)}") from None
        made.append(d)


def _probe(path: Path) -> None:
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:  # a stale temporary file of ours: writable if replaceable
        fd = None
    except OSError as exc:
        raise OutputError(0, f"cannot write in {path.parent}: {_reason(exc)}") from None
    if fd is not None:
        try:
            os.write(fd, b"x")
        except OSError as exc:
            raise OutputError(0, f"cannot write in {path.parent}: {_reason(exc)}") from None
        finally:
            os.close(fd)
            path.unlink(missing_ok=True)


def ignore_sigint() -> None:
    """Pool worker initializer: Ctrl-C goes to the whole foreground process group; the parent
    handles it (ends the workers), the workers ignore it (no traceback from each). SIGTERM, the
    parent's way to end them, kills a worker at once (a forked worker would otherwise inherit
    the parent's handler and take it as an interrupt of its run)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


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


def terminate_pool(pool: Any) -> None:
    """End a :class:`concurrent.futures.ProcessPoolExecutor` now: cancel what has not started
    and terminate the workers (which ignore SIGINT) instead of waiting for their runs."""
    processes = list(getattr(pool, "_processes", {}).values())  # before shutdown clears it
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        with contextlib.suppress(OSError, ValueError):
            p.terminate()
    for p in processes:
        with contextlib.suppress(OSError, ValueError, AssertionError):
            p.join(timeout=5)


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value
