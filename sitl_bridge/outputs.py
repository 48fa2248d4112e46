"""Every file the tool writes goes through here: ``summary.json``, ``trajectory.csv`` and
``trajectory.png`` of a run, ``batch.csv``, ``batch.png`` and the run files of a batch,
``scenario random --out``, ``identify``'s configuration and every ``.tlog``.

The rules, in one place:

* a destination that exists must be a regular file (a FIFO, a device such as ``/dev/null``, a
  directory or a symbolic link is refused with :class:`OutputError`, never replaced or
  written through);
* the data goes to a temporary file made by :func:`tempfile.mkstemp` in the destination's own
  directory (an unpredictable name, created with ``O_EXCL | O_NOFOLLOW``), which is renamed over
  the destination only when every byte is written and the file is closed;
* on any failure (a full disk that shows only when the last buffer is flushed or the file
  closed, a signal, anything) the temporary file is removed: the destination holds the old file
  or the new one, never part of one.

:func:`append_regular` opens a file for appending (``batch.csv`` as runs finish) under the same
rules, without blocking on a FIFO. :func:`read_regular` reads a file back the same way.
:func:`lock_directory` takes an exclusive ``flock`` on a lock file of a directory, so that two
processes never write into one output directory at once. :func:`check_output_dir` checks,
before a run flies, that its directory can be made and its files written (leaving nothing
behind); :func:`json_safe` makes values JSON can carry (no NaN, no infinity). This module
imports only the standard library."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import math
import os
import stat
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import IO, Any

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)


class OutputError(OSError):
    """An output file or directory that cannot be written; ``str()`` is one line."""

    def __str__(self) -> str:
        return self.strerror or super().__str__()


def _reason(exc: BaseException) -> str:
    if isinstance(exc, OSError):
        return exc.strerror or str(exc) or type(exc).__name__
    return str(exc) or type(exc).__name__


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def check_destination(path: str | os.PathLike[str]) -> Path:
    """``path`` as a :class:`Path` when it is absent or a regular file (not followed if it is
    a link); :class:`OutputError` naming it and what it is otherwise (also when its directory
    is missing)."""
    p = Path(path)
    if not os.fspath(p).strip():
        raise OutputError(0, "the file name must not be empty")
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        parent = p.parent
        if not parent.is_dir():
            raise OutputError(0, f"cannot write {p}: {parent} is not a directory") from None
        return p
    except OSError as exc:
        raise OutputError(0, f"cannot write {p}: {_reason(exc)}") from None
    if not stat.S_ISREG(st.st_mode):
        raise OutputError(0, f"{p} exists and is {_kind(st.st_mode)} (only a regular file "
                             "is replaced)")  # fmt: skip
    return p


def _umask_mode(mode: int) -> int:
    """``mode`` as the process's umask leaves it (read from /proc where there is one: setting
    the umask to read it would change it for every thread for a moment)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            umask = next(int(ln.split()[1], 8) for ln in f if ln.startswith("Umask:"))
    except (OSError, StopIteration, ValueError, IndexError):
        umask = os.umask(0)
        os.umask(umask)
    return mode & ~umask


class AtomicFile:
    """A file being written to ``path`` through a temporary file beside it: :meth:`write`,
    then :meth:`commit` (renames it into place) or :meth:`abort` (removes it). Also a context
    manager that commits on a normal exit and aborts on an exception. Errors are
    :class:`OutputError` naming the destination; after one, nothing is left behind."""

    def __init__(self, path: str | os.PathLike[str], mode: int = 0o666,
                 buffering: int = 1 << 16) -> None:  # fmt: skip
        self.path = check_destination(path)
        self._mode = _umask_mode(mode)  # as an ordinary file would be (mkstemp makes 0600)
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp",
                                       dir=self.path.parent)  # fmt: skip
        except OSError as exc:
            raise OutputError(0, f"cannot write {self.path}: {_reason(exc)}") from None
        self.tmp = Path(tmp)
        self._f: IO[bytes] | None = os.fdopen(fd, "wb", buffering=buffering)
        self.bytes = 0

    def write(self, data: bytes) -> None:
        if self._f is None:
            raise OutputError(0, f"{self.path}: already closed")
        try:
            self._f.write(data)
        except BaseException as exc:
            self._fail(exc)
        self.bytes += len(data)

    def _fail(self, exc: BaseException):
        self.abort()
        if isinstance(exc, OSError):
            raise OutputError(exc.errno or 0, f"cannot write {self.path}: {_reason(exc)}") from None
        raise exc

    def finish(self) -> None:
        """Flush and close the temporary file (a full disk shows here at the latest)."""
        f, self._f = self._f, None
        if f is None:
            return
        try:
            f.flush()
            os.fchmod(f.fileno(), self._mode)
            f.close()
        except BaseException as exc:
            with contextlib.suppress(OSError):
                f.close()
            self._f = None
            self._fail(exc)

    def publish(self) -> None:
        """Rename the finished temporary file over the destination (checked again: it must
        still be absent or a regular file)."""
        try:
            check_destination(self.path)
            os.replace(self.tmp, self.path)
        except BaseException as exc:
            self._fail(exc)

    def commit(self) -> Path:
        self.finish()
        self.publish()
        return self.path

    def abort(self) -> None:
        f, self._f = self._f, None
        if f is not None:
            with contextlib.suppress(OSError):
                f.close()
        with contextlib.suppress(OSError):
            self.tmp.unlink()

    @property
    def closed(self) -> bool:
        return self._f is None

    def __enter__(self) -> AtomicFile:
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            self.commit()
        else:
            self.abort()


def write_atomic(path: str | os.PathLike[str], data: bytes | str) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` by the rules of this module."""
    f = AtomicFile(path)
    f.write(data.encode("utf-8") if isinstance(data, str) else data)
    return f.commit()


def write_files_together(out_dir: str | os.PathLike[str], files: Mapping[str, bytes]) -> None:
    """Write every ``name: data`` of ``files`` into ``out_dir`` (made if missing): all to
    temporary files first, then renamed into place, so that either every file is new or (on an
    error, raised as :class:`OutputError`) none is and no temporary file is left."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(0, f"cannot write {exc.filename or out}: {_reason(exc)}") from None
    pending: list[AtomicFile] = []
    try:
        for name in files:
            check_destination(out / name)  # all refused before any is written
        for name, data in files.items():
            f = AtomicFile(out / name)
            pending.append(f)
            f.write(data)
            f.finish()
        done: list[Path] = []
        try:
            for f in pending:
                f.publish()
                done.append(f.path)
        except BaseException:
            for p in done:  # none of this set, rather than a mix of two runs
                with contextlib.suppress(OSError):
                    p.unlink()
            raise
    finally:
        for f in pending:
            f.abort()  # a no-op for the published ones (their temporary name is gone)


def _open_regular(path: Path, flags: int, mode: int = 0o666) -> int:
    """An fd of the regular file at ``path``, opened without following a link and without
    blocking on a FIFO; :class:`OutputError` for anything else."""
    try:
        fd = os.open(path, flags | _NOFOLLOW | _CLOEXEC | os.O_NONBLOCK, mode)
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.EMLINK):
            raise OutputError(0, f"{path} is a symbolic link (not followed)") from None
        if exc.errno == errno.ENXIO:  # a FIFO nobody reads
            raise OutputError(0, f"{path} exists and is a FIFO (only a regular file "
                                 "is used)") from None  # fmt: skip
        raise OutputError(exc.errno or 0, f"cannot open {path}: {_reason(exc)}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise OutputError(0, f"{path} exists and is {_kind(st.st_mode)} (only a regular file "
                             "is used)")  # fmt: skip
    os.set_blocking(fd, True)
    return fd


def append_regular(path: str | os.PathLike[str], create: bool = True) -> IO[str]:
    """``path`` opened for appending text (made if missing and ``create``), by this module's
    rules: never through a link, never a FIFO or device, never blocking."""
    p = Path(path)
    flags = os.O_WRONLY | os.O_APPEND | (os.O_CREAT if create else 0)
    fd = _open_regular(p, flags, 0o666)
    return os.fdopen(fd, "a", encoding="utf-8", newline="")


def read_regular(path: str | os.PathLike[str], max_bytes: int = 1 << 30) -> bytes | None:
    """The bytes of the regular file at ``path``, None when there is none; :class:`OutputError`
    when it is a link, a FIFO, a device or a directory, or larger than ``max_bytes``."""
    p = Path(path)
    try:
        os.lstat(p)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise OutputError(0, f"cannot read {p}: {_reason(exc)}") from None
    fd = _open_regular(p, os.O_RDONLY)
    try:
        with os.fdopen(fd, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise OutputError(0, f"cannot read {p}: {_reason(exc)}") from None
    if len(data) > max_bytes:
        raise OutputError(0, f"{p} is larger than {max_bytes} bytes")
    return data


class DirectoryLockedError(OutputError):
    """Another process holds the lock of an output directory."""


LOCK_NAME = ".sitl-bridge.lock"


@contextlib.contextmanager
def lock_directory(directory: str | os.PathLike[str], what: str = "process") -> Iterator[Path]:
    """Hold an exclusive ``fcntl.flock`` on ``directory/.sitl-bridge.lock`` (made if missing)
    for the block: :class:`DirectoryLockedError` at once (no waiting) when another ``what`` holds
    it. The lock ends with the process, however it ends; the file stays (removing it would
    race with the next taker)."""
    lock = Path(directory) / LOCK_NAME
    fd = _open_regular(lock, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            who = f" (pid {holder})" if holder.isdigit() else ""
            raise DirectoryLockedError(0, f"{directory} is in use by another {what}{who}; wait for "
                                     "it to end or choose another directory") from None  # fmt: skip
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield lock
    finally:
        os.close(fd)  # releases the lock


def _strerror(exc: OSError) -> str:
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
        raise OutputError(0, f"cannot use {exc.filename or out}: {_strerror(exc)}") from None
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
            raise OutputError(0, f"cannot create {d}: {_strerror(exc)}") from None
        made.append(d)


def _probe(path: Path) -> None:
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:  # a stale temporary file of ours: writable if replaceable
        fd = None
    except OSError as exc:
        raise OutputError(0, f"cannot write in {path.parent}: {_strerror(exc)}") from None
    if fd is not None:
        try:
            os.write(fd, b"x")
        except OSError as exc:
            raise OutputError(0, f"cannot write in {path.parent}: {_strerror(exc)}") from None
        finally:
            os.close(fd)
            path.unlink(missing_ok=True)


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value
