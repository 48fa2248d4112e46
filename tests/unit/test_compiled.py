"""Compiled planner functions (sitl_bridge.compiled): the C that CasADi writes for the Newton
KKT functions, built by the machine's compiler, gives the virtual machine's numbers; a compiler
that fails leaves the virtual machine and one warning; a built library is reused."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from planners import cptd, newton
from planners.model import TYPE2, State
from sitl_bridge import compiled


@pytest.mark.slow
def test_compiled_kkt_functions_give_the_virtual_machines_numbers(tmp_path):
    rng = np.random.default_rng(7)
    build = compiled.compiler(tmp_path)
    for problem, n in ((2, 4), (2, 2), (3, 4)):
        ev = newton._Evaluator(problem, n)
        fn = build(ev.sx_function)
        assert fn is not None
        for _ in range(20):
            z = rng.uniform(-0.02, 0.02, ev.nz)
            z[2 * n :] = rng.uniform(0.01, 1.0, n)
            p = np.array(
                [
                    rng.uniform(-9e3, 9e3),
                    rng.uniform(-9e3, 9e3),
                    rng.uniform(-3, 3),
                    rng.uniform(121, 148),
                    1.0,
                    0.21,
                    121.0,
                    148.0,
                    0.349,
                    150.0,
                    1.0,
                ]
            )
            lam = rng.normal(size=ev.nc)
            ev.bind(None)
            vm = ev(z, p, lam)
            ev.bind(lambda f, fn=fn: fn if f.name() == fn.name() else None)
            assert ev.compiled
            c = ev(z, p, lam)
            for a, b in zip(vm[:4], c[:4], strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
            assert c[4] == pytest.approx(vm[4], rel=1e-12)
    libs = sorted(tmp_path.glob("*.so"))
    assert len(libs) == 3
    stamps = [lib.stat().st_mtime_ns for lib in libs]
    again = compiled.compiler(tmp_path)
    ev = newton._Evaluator(2, 4)
    assert again(ev.sx_function) is not None
    assert [lib.stat().st_mtime_ns for lib in sorted(tmp_path.glob("*.so"))] == stamps


def test_a_failing_compiler_warns_once_and_the_answers_stay(tmp_path):
    build = compiled.compiler(tmp_path, cc=str(tmp_path / "no-such-cc"))
    ev = newton._Evaluator(2, 4)
    with pytest.warns(RuntimeWarning, match="not compiled"):
        assert build(ev.sx_function) is None
    assert build(newton._Evaluator(3, 4).sx_function) is None  # no second warning, no retry
    state = State(0.0, 0.0, 0.4, 130.0)
    target = (14000.0, -6000.0)
    p1 = cptd.solve_problem1(state, target, TYPE2)
    before = cptd.solve_problem2(state, target, TYPE2, 1.3 * p1.time_s, min_time=p1)
    saved = newton._compiler
    newton.use_compiler(build)
    try:
        after = cptd.solve_problem2(state, target, TYPE2, 1.3 * p1.time_s, min_time=p1)
    finally:
        newton.use_compiler(saved)
    assert after.plan == before.plan and after.method == before.method


def test_install_can_be_turned_off():
    code = (
        "from sitl_bridge import compiled; from planners import newton; "
        "print(compiled.install(), newton.kkt_function(2, 4).compiled)"
    )
    env = dict(os.environ, SITL_BRIDGE_COMPILE="0")
    off = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert off.stdout.split() == ["False", "False"], off.stderr


def test_a_cache_others_can_write_to_is_refused(tmp_path):
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    build = compiled.compiler(shared)
    with pytest.warns(RuntimeWarning, match="writable by other users"):
        assert build(newton._Evaluator(2, 4).sx_function) is None
    assert not list(shared.glob("*.so"))


# ---------------------------------------------------------------- what the cache trusts (issue 17)

ROOT_ONLY = pytest.mark.skipif(
    os.geteuid() != 0, reason="needs root to give a directory another owner (chown)"
)
NOBODY = 65534


def _planted(tmp_path, directory, marker):
    """A real library that writes ``marker`` when loaded (its constructor), placed in
    ``directory`` under the name the cache would load for the (2, 4) KKT function."""
    src = tmp_path / "evil.c"
    src.write_text(
        "#include <stdio.h>\n"
        "__attribute__((constructor)) static void planted(void) {\n"
        f'  FILE *f = fopen("{marker}", "w"); if (f) {{ fputs("ran", f); fclose(f); }}\n'
        "}\n"
    )
    out = tmp_path / "evil.so"
    subprocess.run(["cc", "-shared", "-fPIC", str(src), "-o", str(out)], check=True)
    fn = newton._Evaluator(2, 4).sx_function
    gen = compiled.ca.CodeGenerator(fn.name(), {"with_header": False})
    gen.add(fn)
    stem = compiled.library_stem(fn.name(), gen.dump(), "cc")
    lib = directory / f"{stem}.{compiled._sha256(out)}.so"
    lib.write_bytes(out.read_bytes())
    return fn, lib


@ROOT_ONLY
def test_a_planted_library_in_a_directory_of_another_owner_is_not_loaded(tmp_path):
    other = tmp_path / "other"
    other.mkdir(mode=0o755)
    marker = tmp_path / "ran"
    fn, lib = _planted(tmp_path, other, marker)
    os.chown(other, NOBODY, NOBODY)
    os.chown(lib, NOBODY, NOBODY)
    build = compiled.compiler(other, cc="cc")
    with pytest.warns(RuntimeWarning, match="owned by uid 65534"):
        assert build(fn) is None
    assert not marker.exists()  # its constructor never ran
    # the same directory of ours, inside one of another owner's: refused too
    mine = other / "mine"
    mine.mkdir(mode=0o700)
    _planted(tmp_path, mine, marker)
    with pytest.warns(RuntimeWarning, match="who\\s+could replace the cache"):
        assert compiled.compiler(mine, cc="cc")(fn) is None
    assert not marker.exists()


def test_the_planted_library_is_real_it_runs_when_loaded(tmp_path):
    # the other tests' planted library does run its constructor when a cache loads it (so
    # they show a refusal, not a library that could not have run)
    marker = tmp_path / "ran"
    fn, lib = _planted(tmp_path, tmp_path, marker)
    with pytest.raises(RuntimeError, match="Could not find any function"):
        compiled.ca.external(fn.name(), str(lib))  # loaded (its constructor runs), then refused
    assert marker.read_text() == "ran"


def test_a_symlinked_cache_directory_is_not_followed(tmp_path):
    real = tmp_path / "real"
    real.mkdir(mode=0o700)
    marker = tmp_path / "ran"
    fn, _ = _planted(tmp_path, real, marker)
    link = tmp_path / "cache"
    link.symlink_to(real)
    with pytest.warns(RuntimeWarning, match="symbolic link"):
        assert compiled.compiler(link, cc="cc")(fn) is None
    assert not marker.exists()


def test_a_truncated_library_is_rebuilt_with_one_warning(tmp_path):
    fn = newton._Evaluator(2, 4).sx_function
    assert compiled.compiler(tmp_path)(fn) is not None
    (lib,) = tmp_path.glob("*.so")
    data = lib.read_bytes()
    lib.write_bytes(data[: len(data) // 3])  # as a full disk or a killed copy leaves it
    code = (
        "import sys, warnings; from pathlib import Path; from sitl_bridge import compiled; "
        "from planners import newton; warnings.simplefilter('always'); "
        "fn = newton._Evaluator(2, 4).sx_function; "
        "f = compiled.compiler(Path(sys.argv[1]))(fn); print(f is not None)"
    )
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]  # not SIGBUS (-7)
    assert done.stdout.split() == ["True"]
    assert done.stderr.count("is rebuilt") == 1, done.stderr
    (again,) = tmp_path.glob("*.so")
    assert compiled._sha256(again) == again.name[:-3].rpartition(".")[2]
    assert again.stat().st_size == len(data)


@pytest.mark.slow
def test_compiled_step_and_slow_down_functions_give_the_virtual_machines_numbers(tmp_path):
    """Issue 16: the compiled Newton step (the reduced KKT system solved in C) and the compiled
    turn-then-straight extremal give CasADi's virtual machine's numbers."""
    from planners import extremal

    rng = np.random.default_rng(8)
    build = compiled.compiler(tmp_path)
    ev = newton._Evaluator(2, 4)
    step = build(ev.step_sx_function)
    assert step is not None
    for _ in range(20):
        z = rng.uniform(-0.02, 0.02, ev.nz)
        z[8:] = rng.uniform(0.01, 1.0, 4)
        z[4:8] = rng.uniform(0.0, 1.0, 4)
        p = np.array([rng.uniform(-9e3, 9e3), rng.uniform(-9e3, 9e3), rng.uniform(-3, 3),
                      rng.uniform(121, 148), 1.0, 0.21, 121.0, 148.0, 0.349, 150.0,
                      1.0])  # fmt: skip
        act = np.concatenate([rng.integers(-1, 2, 4), rng.integers(-1, 2, 4),
                              rng.integers(0, 2, 4), [1e-3, rng.integers(0, 2)]])  # fmt: skip
        act = act.astype(float)  # bounds per piece, the proximal term, the feasibility step
        lam = rng.normal(size=ev.nc)
        vm = np.array(ev.step_sx_function(z, p, lam, act)).ravel()
        c = np.array(step(z, p, lam, act)).ravel()
        good = np.isfinite(vm)
        assert good[:4].all()
        np.testing.assert_array_equal(good, np.isfinite(c))
        np.testing.assert_allclose(c[good], vm[good], rtol=1e-9, atol=1e-12)
    fn = extremal._tts_function(32).sx_function
    slow = build(fn)
    assert slow is not None
    for _ in range(10):
        rows = [[rng.uniform(-9e3, 9e3), rng.uniform(-9e3, 9e3), rng.uniform(-3, 3), 130.0, 0.0,
                 0.0, rng.uniform(121.0, 148.0), rng.choice([-1.0, 1.0]),
                 rng.choice([0.0, 1500.0]), rng.choice([-1.0, 1.0])]
                for _ in range(32)]  # fmt: skip
        arg = np.concatenate([[0.21, 0.349, 0.0], np.ravel(rows)])
        vm = np.array(fn(arg)).ravel()
        c = np.array(slow(arg)).ravel()
        assert np.isfinite(vm).all()
        np.testing.assert_allclose(c, vm, rtol=1e-10, atol=1e-9)
