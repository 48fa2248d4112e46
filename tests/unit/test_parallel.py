"""The pool-or-map decision (issue 9, item 4): pure, and it follows the measured costs."""

from __future__ import annotations

import pytest

from sitl_bridge.parallel import choose_map


def test_small_scenarios_use_plain_map_and_one_core_never_pools():
    assert not choose_map(3, 4, 2).use_pool
    assert not choose_map(30, 40, 1).use_pool
    assert choose_map(30, 40, 1).workers == 1


def test_large_scenarios_and_the_paper_formulation_use_the_pool():
    big = choose_map(30, 40, 2)
    assert big.use_pool and big.workers == 2 and big.expected_saving_s > 0
    assert choose_map(5, 10, 2, "paper").use_pool  # an NLP for every pair


def test_a_cheaper_pool_pays_sooner():
    slow = choose_map(5, 10, 2, pool_call_s=0.05)
    fast = choose_map(5, 10, 2, pool_call_s=1e-4)
    assert not slow.use_pool and fast.use_pool


def test_bad_arguments_are_errors():
    with pytest.raises(ValueError, match="cpu_count"):
        choose_map(3, 3, 0)
    with pytest.raises(ValueError, match="formulation"):
        choose_map(3, 3, 2, "magic")
