"""Newton's loop in compiled chunks (issue 16): many steps per compiled call
(``planners.newton._newton_chunked``) give the same iterates, counts and answers as one call a
step (``_newton_fast``), on the Newton starts that real solves of seeded Problem 1, 2 and 3
cases make; with the chunk shorter than a start's steps (called again with the steps left) and
with the budget ending inside a chunk; in CasADi's virtual machine and compiled."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from planners import cptd, newton
from planners.model import TYPE1, TYPE2, State
from planners.strategy import StrategyConfig

DECISION_STARTS = StrategyConfig().decision_starts


def _states(rng: np.random.Generator, n: int, near_m: float, far_m: float):
    out = []
    for _ in range(n):
        vt = (TYPE1, TYPE2)[int(rng.integers(0, 2))]
        dist = float(np.exp(rng.uniform(math.log(near_m), math.log(far_m))))
        b = rng.uniform(-math.pi, math.pi)
        st = State(dist * math.cos(b), dist * math.sin(b), rng.uniform(-math.pi, math.pi),
                   rng.uniform(121.0, 148.0))  # fmt: skip
        out.append((st, vt))
    return out


def recorded_starts(seed: int, n2: int, n3: int) -> list[tuple]:
    """The Newton starts (arguments of ``newton._newton_one``) of decisions' solves (no
    IPOPT): Problem 1 of vehicles 0.3-40 km from their target (the close ones by Newton),
    Problem 2 at T / T_min uniform in [1, 3], Problem 3 onto circles of 800-3000 m."""
    rng = np.random.default_rng(seed)
    calls: list[tuple] = []
    real = newton._newton_one

    def recording(ev, z0, p, rate0, q0, rho0=newton.RHO0):
        arrays = [np.array(a, dtype=float) for a in (z0, p, rate0, q0)]
        calls.append((ev.problem, ev.n, *arrays, float(rho0)))
        return real(ev, z0, p, rate0, q0, rho0)

    newton._newton_one = recording
    try:
        for st, vt in _states(rng, n2, 300.0, 40000.0):
            p1 = cptd.solve_problem1(st, (0.0, 0.0), vt, ipopt=False)
            if p1.ok:
                T = float(rng.uniform(1.0, 3.0)) * p1.time_s
                cptd.solve_problem2(st, (0.0, 0.0), vt, T, min_time=p1, ipopt=False,
                                    max_starts=DECISION_STARTS)  # fmt: skip
        for st, vt in _states(rng, n3, 300.0, 40000.0):
            cptd.solve_problem3(st, (0.0, 0.0), float(rng.uniform(800.0, 3000.0)), vt, 0,
                                ipopt=False)  # fmt: skip
    finally:
        newton._newton_one = real
    return calls


def both_loops(call, ev=None):
    """(z, f, ok) of the start ``call`` by the per-step loop and by the chunked one."""
    problem, n, z0, p, rate0, q0, rho0 = call
    ev = ev or newton.kkt_function(problem, n)
    out = []
    saved = newton.FAST_CHUNKS
    try:
        for chunked in (False, True):
            newton.FAST_CHUNKS = chunked
            z, f, ok = newton._newton_one(ev, z0, p, rate0, q0, rho0)
            out.append((np.array(z), float(f), bool(ok)))
    finally:
        newton.FAST_CHUNKS = saved
    return out


def assert_same(a, b):
    (za, fa, oka), (zb, fb, okb) = a, b
    assert za.tobytes() == zb.tobytes()  # bit for bit
    assert fa == fb or (math.isnan(fa) and math.isnan(fb))
    assert oka == okb


@pytest.fixture(scope="module")
def starts():
    calls = recorded_starts(1707, 16, 8)
    # measured: 52 starts (15 of Problem 1, 21 of 2, 16 of 3), 28 of them verified
    assert {c[0] for c in calls} == {1, 2, 3}
    assert len(calls) >= 26
    return calls


@pytest.mark.slow
@pytest.mark.parametrize("compiled", [False, True], ids=["vm", "compiled"])
def test_chunked_newton_gives_the_per_step_answers(starts, compiled):
    if compiled:  # the C functions, as a run has them (from the cache, else compiled now)
        from sitl_bridge import compiled as sitl_compiled

        if not sitl_compiled.install() or not newton.kkt_function(2, 4).step_compiled:
            pytest.skip("no compiled functions here (SITL_BRIDGE_COMPILE=0 or no compiler)")
    verified = 0
    for call in starts:
        ev = newton.kkt_function(call[0], call[1])
        assert ev.chunk_compiled == ev.step_compiled
        per_step, chunked = both_loops(call, None if compiled else _vm(call[0], call[1]))
        assert_same(per_step, chunked)
        verified += chunked[2]
    assert verified >= 14  # measured 28: the sample has starts that verify and that fail


@functools.cache
def _vm(problem: int, n: int) -> newton._Evaluator:
    """An evaluator of its own, in CasADi's virtual machine (whatever the process has)."""
    return newton._Evaluator(problem, n)


@pytest.mark.slow
def test_short_chunks_and_budgets_ending_inside_them_give_the_same_answers(starts):
    saved = newton.CHUNK_STEPS, newton.NEWTON_ITERS
    try:
        newton.CHUNK_STEPS = 3  # a start needs many chunks: the steps left carry over
        evs = {}
        for problem, n in {(c[0], c[1]) for c in starts}:
            evs[problem, n] = ev = newton._Evaluator(problem, n)  # CasADi's virtual machine
            assert not ev.chunk_compiled
        for iters in (0, 1, 7, saved[1]):
            newton.NEWTON_ITERS = iters
            for call in starts[::3]:
                per_step, chunked = both_loops(call, evs[call[0], call[1]])
                assert_same(per_step, chunked)
    finally:
        newton.CHUNK_STEPS, newton.NEWTON_ITERS = saved


def test_every_piece_count_has_its_chunk_built_with_the_kkt_functions():
    # what warms the KKT functions (cptd.default_nlp, the runner's warm-up) builds the chunks
    for problem in (1, 2, 3):
        cptd.default_nlp(problem)
    for problem, counts in ((1, (4,)), (2, (1, 2, 3, 4)), (3, (4,))):
        for n in counts:
            ev = newton._build_kkt(problem, n)
            assert ev.chunk_sx_function.name() == f"p{problem}_chunk{n}_{newton.CHUNK_STEPS}"
            assert ev.chunk_compiled == ev.step_compiled


@pytest.mark.slow
def test_the_step_is_compiled_once_in_its_chunks_library(tmp_path, starts):
    from sitl_bridge import compiled as sitl_compiled

    ev = newton._Evaluator(2, 4)
    ev.bind(sitl_compiled.compiler(tmp_path))
    if not ev.compiled:
        pytest.skip("no C compiler here")
    assert ev.chunk_compiled and ev.step_compiled
    # two libraries (the KKT parts; the chunk, which exports the step it calls), not three
    names = sorted(lib.name.partition("-")[0] for lib in tmp_path.glob("*.so"))
    assert names == [f"p2_chunk4_{newton.CHUNK_STEPS}", "p2_kkt4"]
    for call in [c for c in starts if c[:2] == (2, 4)][:5]:
        assert_same(*both_loops(call, ev))
