"""The paper's three time-optimal control problems (Section V), solved by CPTD with CasADi: the
public API. Where each part lives:

* :mod:`planners.problem1`: Problem 1, one vehicle to a target point, free terminal time,
  minimum time (constraint (7)); the closed-form extremal first, the NLP near the target.
* :mod:`planners.problem2`: Problem 2, one vehicle to a target point at a given terminal time T
  (the group's), minimum energy; Newton on the NLP's KKT system from the extremal families,
  the NLP when that does not verify (or, with ``ipopt=False``, as decisions run it, the best
  verified feasible plan: no IPOPT).
* :mod:`planners.problem3`: Problem 3, one vehicle to a circle of radius R around a target,
  tangentially, in a given direction of circulation (or the faster of the two), minimum time;
  the closed-form extremal first, the NLP near the circle.
* :mod:`planners.paper`: the paper's formulation (Section V-B, Table IV's defaults).
* :mod:`planners.nlp`: the project's default formulation (free switching times), its IPOPT
  solvers and the :class:`Solution` record; :mod:`planners.extremal`: the turn-then-straight
  extremals that Problems 1 and 3 share; :mod:`planners.model`: model (1) itself.

Formulations: ``default`` (reaches the true optimum of model (1) under (2)-(3)) and ``paper``.
"""

from __future__ import annotations

from planners import extremal
from planners.extremal import ClosedForm
from planners.model import TYPE1, State
from planners.newton import kkt_function, restore_feasibility
from planners.nlp import (
    CASADI_OPS,
    FORMULATIONS,
    MISS_TOL_M,
    N_PARAMS,
    N_PIECES,
    T_SCALE_S,
    Solution,
    nlp_params,
    pieces_to_z,
    plan_energy,
)
from planners.nlp import default_nlp as _nlp_solver
from planners.paper import paper_nlp
from planners.problem1 import closed_form_min_time, solve_problem1
from planners.problem2 import Problem2Task, solve_problem2, solve_problem2_batch
from planners.problem3 import closed_form_to_circle, solve_problem3, solve_problem3_batch


def default_nlp(problem: int, n: int = N_PIECES):
    """The default formulation's IPOPT solver for ``problem`` (built once); building it also
    builds the CasADi functions of the Newton paths (Problem 2's for every number of pieces a
    warm replan may have left), so that warming the solvers before a run warms both."""
    if n == N_PIECES:
        for pieces in range(1, N_PIECES + 1) if problem == 2 else (N_PIECES,):
            kkt_function(problem, pieces)
    return _nlp_solver(problem, n)


def warm_up(formulation: str = "default", n_p: int = 5, p: int = 10, ipopt: bool = True) -> None:
    """Everything a run can need, built and run once before its clock starts: the default
    NLP's IPOPT solvers and Newton functions of Problems 1-3 for every number of pieces a
    decision or replan can have (:func:`default_nlp`), the paper's NLPs for ``n_p`` and
    ``p`` with that formulation, and one solve along each path a decision takes (the closed
    forms, Newton, the feasible fallbacks, and IPOPT's only with ``ipopt``), so that the
    first decision of a fresh process pays for nothing the later ones do not."""
    extremal.warm_up()  # the closed form's compiled functions, every entry count
    for problem in (1, 2, 3):
        default_nlp(problem)
    if formulation == "paper":
        for problem in (1, 2, 3):
            paper_nlp(problem, n_p, p)
    st, vt = State(0.0, 0.0, 0.0, 135.0), TYPE1
    far, near = (9000.0, 4000.0), (300.0, 500.0)  # a closed-form pair, and one for the NLP
    for with_ipopt in (False, True) if ipopt else (False,):
        for target in (far, near):
            p1 = solve_problem1(st, target, vt, ipopt=with_ipopt)
            if p1.ok:
                for ratio in (1.1, 1.6):
                    solve_problem2(st, target, vt, ratio * p1.time_s, min_time=p1, ipopt=with_ipopt)
            solve_problem3(st, target, 1500.0, vt, 0, ipopt=with_ipopt)
    z = pieces_to_z([(0.0, vt.v_max_mps, 60.0), (0.0, vt.v_min_mps, 60.0)], vt)
    restore_feasibility(z, nlp_params(st, far, vt, 120.0), 2)  # the fallback's own path
    # every size of the compiled turn-then-straight (the solves above need one; Problem 2's
    # orbit start, reached in a fallback, the other: 40-50 ms inside a decision otherwise)
    for size in extremal._TTS_SIZES:
        extremal._tts_function(size)


__all__ = [
    "CASADI_OPS",
    "FORMULATIONS",
    "MISS_TOL_M",
    "N_PARAMS",
    "N_PIECES",
    "T_SCALE_S",
    "ClosedForm",
    "Problem2Task",
    "Solution",
    "closed_form_min_time",
    "closed_form_to_circle",
    "default_nlp",
    "paper_nlp",
    "plan_energy",
    "solve_problem1",
    "solve_problem2",
    "solve_problem2_batch",
    "solve_problem3",
    "solve_problem3_batch",
    "warm_up",
]
