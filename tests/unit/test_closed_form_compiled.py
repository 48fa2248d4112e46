"""The closed form of Problems 1 and 3 (:func:`planners.extremal.extremal_min_time`) in
compiled functions equals its numpy reference (``extremal.COMPILED_CLOSED_FORM`` False): the
same pairs settled, the same turn side, times within 1e-9 s, over seeded pair sets of every
placement (close, clustered, spread, behind, far), both vehicle types, points and circles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners import extremal
from planners.model import TYPE1, TYPE2
from planners.problem1 import closed_form_min_time
from planners.problem3 import closed_form_to_circle

SCALES_M = (300.0, 1500.0, 5000.0, 20000.0, 40000.0)  # close ... spread


def pair_sets(n: int, seed: int):
    """Seeded fleets (1-11 vehicles) and target sets (1-15) at each scale, every third set
    with every vehicle heading away from the targets' centre (targets behind)."""
    rng = np.random.default_rng(seed)
    for k in range(n):
        scale = SCALES_M[k % len(SCALES_M)]
        m, q = int(rng.integers(1, 12)), int(rng.integers(1, 16))
        st = np.column_stack([
            rng.uniform(-scale, scale, m), rng.uniform(-scale, scale, m),
            rng.uniform(-math.pi, math.pi, m), rng.uniform(121.0, 148.0, m),
        ])  # fmt: skip
        xy = np.column_stack([rng.uniform(-scale, scale, q), rng.uniform(-scale, scale, q)])
        if k % 3 == 2:
            c = xy.mean(axis=0)
            st[:, 2] = np.arctan2(st[:, 1] - c[1], st[:, 0] - c[0])
        yield (TYPE1, TYPE2)[k % 2], st, xy


def both(fn, *args):
    old = extremal.COMPILED_CLOSED_FORM
    try:
        extremal.COMPILED_CLOSED_FORM = False
        ref = fn(*args)
        extremal.COMPILED_CLOSED_FORM = True
        new = fn(*args)
    finally:
        extremal.COMPILED_CLOSED_FORM = old
    return ref, new


def assert_same(ref, new, counts):
    np.testing.assert_array_equal(new.valid, ref.valid)
    v = ref.valid
    counts["valid"] += int(v.sum())
    counts["pairs"] += v.size
    np.testing.assert_array_equal(new.turn[v], ref.turn[v])
    for a, b in ((new.time_s, ref.time_s), (new.tau0_s, ref.tau0_s), (new.tau1_s, ref.tau1_s),
                 (new.tau2_s, ref.tau2_s)):  # fmt: skip
        if v.any():  # measured: at most 2.8e-12 s (2740 pairs, 286 of them with a prefix)
            assert np.abs(a[v] - b[v]).max() <= 1e-9
    counts["prefix"] += int((ref.tau0_s[v] > 0).sum())


def test_compiled_problem1_closed_form_equals_numpy():
    counts = {"pairs": 0, "valid": 0, "prefix": 0}
    for vt, st, xy in pair_sets(60, seed=1716):
        args = (st[:, 0:1], st[:, 1:2], st[:, 2:3], st[:, 3:4], xy[None, :, 0], xy[None, :, 1])
        assert_same(*both(closed_form_min_time, *args, vt), counts)
    # the sample reaches both outcomes and the slow-prefix branch
    assert counts["pairs"] > 2000 and 0 < counts["valid"] < counts["pairs"]
    assert counts["prefix"] > 0


def test_compiled_problem3_closed_form_equals_numpy():
    counts = {"pairs": 0, "valid": 0, "prefix": 0}
    for vt, st, xy in pair_sets(20, seed=1717):
        for radius, circ in ((1500.0, 1.0), (800.0, -1.0)):
            args = (st[:, 0:1], st[:, 1:2], st[:, 2:3], st[:, 3:4], xy[None, :, 0],
                    xy[None, :, 1], radius, circ, vt)  # fmt: skip
            assert_same(*both(closed_form_to_circle, *args), counts)
    assert 0 < counts["valid"] < counts["pairs"]


@pytest.mark.parametrize("shape", [(), (1,), (7,), (3, 5)])
def test_compiled_closed_form_keeps_shapes_and_scalars(shape):
    rng = np.random.default_rng(len(shape))
    x0 = rng.uniform(-3000, 3000, shape)
    tx = rng.uniform(-9000, 9000, shape)
    ref, new = both(closed_form_min_time, x0, 0.0, 0.3, 135.0, tx, 4000.0, TYPE1)
    assert new.time_s.shape == ref.time_s.shape == np.shape(x0)
    assert_same(ref, new, {"pairs": 0, "valid": 0, "prefix": 0})
