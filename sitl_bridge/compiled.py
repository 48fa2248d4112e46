"""Compiled planner functions: the CasADi KKT functions of the planners' Newton fast paths
(:mod:`planners.newton`) turned into C by CasADi, compiled once by the machine's C compiler
into a cache directory, and loaded back (about 5 us a call against 31 us in CasADi's virtual
machine; benchmarks/bench_planners.py measures what that gives a solve).

The planners stay pure computation: they only take the compiled CasADi Function that
:func:`compiler` returns for each of theirs (``planners.newton.use_compiler``). Files, the
compiler and its failures are dealt with here: a missing compiler or a failed build gives one
warning and the virtual machine, never a wrong answer. Each library is named by a hash of its
C source and of the CasADi version, so a changed function is compiled anew; it is written under
a temporary name and renamed into place, so processes that compile at once (batch workers)
never load a half-written file. A cache directory that other users can write to is refused
(they could swap in a library of their own): the virtual machine then.

``SITL_BRIDGE_COMPILE=0`` turns it off; ``SITL_BRIDGE_CACHE`` chooses the cache directory
(default ``$XDG_CACHE_HOME/sitl-bridge`` or ``~/.cache/sitl-bridge``); ``CC`` the compiler.
"""

from __future__ import annotations

import hashlib
import os
import shutil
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

    def compile_function(fn: ca.Function) -> ca.Function | None:
        if failed:  # one warning, and no retrying a compiler that does not work
            return None
        try:
            return ca.external(fn.name(), str(_library(fn, directory, cc)))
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


def _library(fn: ca.Function, directory: Path, cc: str) -> Path:
    gen = ca.CodeGenerator(fn.name(), {"with_header": False})
    gen.add(fn)
    source = gen.dump()
    key = hashlib.sha256((ca.__version__ + cc + source).encode()).hexdigest()[:16]
    lib = directory / f"{fn.name()}-{key}.so"
    directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    if directory.stat().st_mode & 0o022:  # others could swap in a library of their own
        raise OSError(f"cache directory {directory} is writable by other users")
    if lib.exists():
        return lib
    if shutil.which(cc) is None:
        raise OSError(f"no C compiler {cc!r} on PATH")
    with tempfile.TemporaryDirectory(dir=directory) as tmp:
        src = Path(tmp) / f"{fn.name()}.c"
        src.write_text(source)
        out = Path(tmp) / lib.name
        done = subprocess.run(
            [cc, "-O2", "-fPIC", "-shared", str(src), "-o", str(out), "-lm"],
            capture_output=True,
            text=True,
            timeout=COMPILE_TIMEOUT_S,
        )
        if done.returncode != 0:
            raise OSError(f"{cc} failed: {done.stderr.strip().splitlines()[-1:]}")
        os.replace(out, lib)  # atomic: another process sees the whole file or none
    return lib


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
