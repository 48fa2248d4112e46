"""Compiled planner functions: the CasADi KKT functions of the planners' Newton fast paths
(:mod:`planners.newton`) turned into C by CasADi, compiled once by the machine's C compiler
into a cache directory, and loaded back (about 5 us a call against 31 us in CasADi's virtual
machine; benchmarks/bench_planners.py measures what that gives a solve).

The planners stay pure computation: they only take the compiled CasADi Function that
:func:`compiler` returns for each of theirs (``planners.newton.use_compiler``). Files, the
compiler and its failures are dealt with here: a missing compiler or a failed build gives one
warning and the virtual machine, never a wrong answer. Each library is named by a hash of its
C source and of the CasADi version (so a changed function is compiled anew) and by the SHA-256
of the library itself, recorded when it is built and checked before it is loaded: a truncated
or changed library is rebuilt with one warning, never loaded. It is written under a temporary
name and renamed into place, so processes that compile at once (batch workers) never load a
half-written file. A library also exports the functions its function calls (a Newton chunk's
step: ``planners.newton._chunk_function``), and asked for next in the same process they are
loaded from it, so that code is compiled once.

Loading a library runs its code, so the cache is trusted only when nobody but the caller (and
root) can change it (:func:`trusted_directory`): a real directory, not a symbolic link, owned by
the caller and writable by nobody else, below directories that only the caller or root can
change. Any other cache is refused with one warning (the virtual machine then).

``SITL_BRIDGE_COMPILE=0`` turns it off; ``SITL_BRIDGE_CACHE`` chooses the cache directory
(default ``$XDG_CACHE_HOME/sitl-bridge`` or ``~/.cache/sitl-bridge``); ``CC`` the compiler.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import shutil
import stat
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

from planners import newton

COMPILE_TIMEOUT_S = 120.0
_installed = False


def cache_dir() -> Path:
    """Where compiled libraries are kept."""
    if os.environ.get("SITL_BRIDGE_CACHE"):
        return Path(os.environ["SITL_BRIDGE_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "sitl-bridge"


def compiler(directory: Path | None = None, cc: str | None = None) -> newton.Compiler:
    """A function CasADi Function -> compiled Function (or None, with a warning, when it cannot
    be built), caching libraries in ``directory``."""
    directory = cache_dir() if directory is None else Path(directory)
    cc = cc or os.environ.get("CC") or "cc"
    failed: list[str] = []
    # the functions that a library built or loaded here exports besides its own (the ones it
    # calls: a Newton chunk's step), by CasADi's identity of the function (held, so never
    # reused): asked for next, they come from that library, compiled once
    exported: dict[int, tuple[ca.Function, Path]] = {}

    def compile_function(fn: ca.Function) -> ca.Function | None:
        if failed:  # one warning, and no retrying a compiler that does not work
            return None
        try:
            known = exported.get(hash(fn))
            if known is not None and known[0].name() == fn.name():
                return ca.external(fn.name(), str(known[1]))
            calls = fn.find_functions()
            lib = _library(fn, directory, cc, calls)
            for dep in calls:
                exported[hash(dep)] = (dep, lib)
            return ca.external(fn.name(), str(lib))
        except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
            failed.append(str(exc))
            warnings.warn(
                f"planner functions not compiled ({exc}); CasADi's virtual machine is used "
                "(slower, same answers)",
                RuntimeWarning,
                stacklevel=2,
            )
            return None

    return compile_function


def _library(fn: ca.Function, directory: Path, cc: str, calls: list | tuple = ()) -> Path:
    """The verified library of ``fn`` (built now if there is none), exporting also the
    functions ``calls`` that ``fn`` calls (their code is in it once either way)."""
    gen = ca.CodeGenerator(fn.name(), {"with_header": False})
    for dep in calls:
        gen.add(dep)
    gen.add(fn)
    source = gen.dump()
    stem = library_stem(fn.name(), source, cc)
    trusted_directory(directory)
    for lib in sorted(directory.glob(f"{stem}.*.so")):
        if _verified(lib):
            return lib
        warnings.warn(
            f"compiled planner function {lib.name} in {directory} does not match the hash it "
            "was built with (truncated or changed); it is rebuilt",
            RuntimeWarning,
            stacklevel=3,
        )
        lib.unlink(missing_ok=True)
    if shutil.which(cc) is None:
        raise OSError(f"no C compiler {cc!r} on PATH")
    with tempfile.TemporaryDirectory(dir=directory) as tmp:
        src = Path(tmp) / f"{fn.name()}.c"
        src.write_text(source)
        out = Path(tmp) / f"{stem}.so"
        done = subprocess.run(
            [cc, "-O2", "-fPIC", "-shared", str(src), "-o", str(out), "-lm"],
            capture_output=True,
            text=True,
            timeout=COMPILE_TIMEOUT_S,
        )
        if done.returncode != 0:
            raise OSError(f"{cc} failed: {done.stderr.strip().splitlines()[-1:]}")
        lib = directory / f"{stem}.{_sha256(out)}.so"  # the hash it is checked against
        os.replace(out, lib)  # atomic: another process sees the whole file or none
    return lib


def library_stem(name: str, source: str, cc: str) -> str:
    """The start of a compiled library's file name: the function's name and a hash of its C
    source, the compiler and the CasADi version (the rest is the SHA-256 of the library)."""
    key = hashlib.sha256((ca.__version__ + cc + source).encode()).hexdigest()[:16]
    return f"{name}-{key}"


def _sha256(path: Path) -> str:
    """SHA-256 of a regular file, read without following a symbolic link."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0))
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise OSError(f"{path} is not a regular file")
        h = hashlib.sha256()
        while chunk := f.read(1 << 20):
            h.update(chunk)
    return h.hexdigest()


def _verified(lib: Path) -> bool:
    """Whether ``lib`` (``<stem>.<sha256>.so``) is a regular file of ours whose bytes have the
    hash its name records (a truncated or changed library does not: loading it could run
    anything, or kill the process with SIGBUS)."""
    recorded = lib.name[: -len(".so")].rpartition(".")[2]
    if len(recorded) != 64:
        return False
    try:
        st = os.lstat(lib)
        if not stat.S_ISREG(st.st_mode) or st.st_uid != os.geteuid() or st.st_mode & 0o022:
            return False
        return hmac.compare_digest(_sha256(lib), recorded)
    except OSError:
        return False


def trusted_directory(directory: Path) -> None:
    """Create ``directory`` (mode 700) if it is missing, and raise OSError unless only the
    caller (and root) can change what is in it: the directory itself must be a real directory
    (not a symbolic link) owned by the caller and not writable by group or others; every
    directory above it, as written and as its symbolic links resolve, must be owned by the
    caller or root and not writable by others (unless sticky, as /tmp is), since whoever can
    write a parent can rename the cache away and put their own in its place."""
    directory = Path(os.path.abspath(directory))
    uid = os.geteuid()
    try:
        st = os.lstat(directory)
    except FileNotFoundError:
        _check_parents(directory.parent, uid)
        directory.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = os.lstat(directory)
    if stat.S_ISLNK(st.st_mode):
        raise OSError(f"cache directory {directory} is a symbolic link (not followed; set "
                      "SITL_BRIDGE_CACHE to the directory itself)")  # fmt: skip
    if not stat.S_ISDIR(st.st_mode):
        raise OSError(f"cache directory {directory} is not a directory")
    if st.st_uid != uid:
        raise OSError(f"cache directory {directory} is owned by uid {st.st_uid}, not by this "
                      f"user (uid {uid}): its libraries are not loaded")  # fmt: skip
    if st.st_mode & 0o022:  # others could swap in a library of their own
        raise OSError(f"cache directory {directory} is writable by other users")
    _check_parents(directory.parent, uid)


def _check_parents(path: Path, uid: int) -> None:
    """Every existing directory from ``path`` up to /, as written (not following symbolic
    links) and as resolved, is owned by ``uid`` or root and not writable by others unless
    sticky."""
    seen: set[Path] = set()
    for start in (path, Path(os.path.realpath(path))):
        for p in (start, *start.parents):
            if p in seen:
                continue
            seen.add(p)
            try:
                st = os.lstat(p)
            except FileNotFoundError:
                continue  # made by us, with mode 700
            if stat.S_ISLNK(st.st_mode):
                continue  # its target is checked as resolved; who can change it, as its parent
            if st.st_uid not in (uid, 0):
                raise OSError(f"cache directory {path}: {p} is owned by uid {st.st_uid}, who "
                              "could replace the cache: its libraries are not loaded")  # fmt: skip
            if st.st_mode & 0o022 and not st.st_mode & stat.S_ISVTX:
                raise OSError(f"cache directory {path}: {p} is writable by other users, who "
                              "could replace the cache: its libraries are not loaded")  # fmt: skip


def install() -> bool:
    """Have the planners use compiled functions in this process (once; a no-op with
    ``SITL_BRIDGE_COMPILE=0``). Returns whether compiling is on."""
    global _installed
    if os.environ.get("SITL_BRIDGE_COMPILE", "1") == "0":
        return False
    if not _installed:
        newton.use_compiler(compiler())
        _installed = True
    return True
