"""``sitl-bridge solve``: one time-optimal control problem, printed as one JSON object."""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict

from planners.model import BUILTIN_TYPES, CommandPlan, RatePlan, State, compass_deg_to_theta
from sitl_bridge.cli.common import UsageError, check


def _floats(text: str, count: int, what: str) -> list[float]:
    parts = text.split(",")
    if len(parts) != count:
        raise UsageError(f"{what}: expected {count} comma-separated numbers, got {text!r}")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise UsageError(f"{what}: not a number in {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise UsageError(f"{what}: numbers must be finite, got {text!r}")
    return values


def _plan_json(plan: RatePlan | CommandPlan | None) -> dict | None:
    if plan is None:
        return None
    if isinstance(plan, RatePlan):
        return {
            "kind": "heading_rate_pieces",
            "omega_dps": [math.degrees(o) for o in plan.omega_rps],
            "v_bar_mps": list(plan.v_bar_mps),
            "tau_s": list(plan.tau_s),
        }
    return {
        "kind": "heading_command_pieces",
        "theta_bar_deg": [math.degrees(t) for t in plan.theta_bar_rad],
        "v_bar_mps": list(plan.v_bar_mps),
        "dt_piece_s": plan.dt_piece_s,
    }


def cmd_solve(args: argparse.Namespace) -> int:
    from planners import cptd
    from planners.dubins import min_time_lower_bound_s

    if args.type not in BUILTIN_TYPES:
        raise UsageError(f"--type: unknown vehicle type {args.type!r} ({', '.join(BUILTIN_TYPES)})")
    vt = BUILTIN_TYPES[args.type]
    x, y, heading_deg, speed = _floats(args.pose, 4, "--pose")
    tx, ty = _floats(args.target, 2, "--target")
    from sitl_bridge.scenario import MAX_DISTANCE_M

    for what, (px, py) in (("--pose", (x, y)), ("--target", (tx, ty))):
        if math.hypot(px, py) > MAX_DISTANCE_M:
            raise UsageError(f"{what}: ({px:g}, {py:g}) is beyond {MAX_DISTANCE_M / 1000:g} km of "
                             "the origin (the local frame's scale)")  # fmt: skip
    if not vt.v_min_mps <= speed <= vt.v_max_mps:
        raise UsageError(
            f"--pose: speed {speed} m/s outside {vt.name}'s {vt.v_min_mps}..{vt.v_max_mps} m/s"
        )
    from sitl_bridge.runspec import RunSpecError, check_number

    try:
        check_number("heading", heading_deg, "heading_deg")
    except RunSpecError as exc:
        raise UsageError(f"--pose: {exc}") from None
    state = State(x, y, compass_deg_to_theta(heading_deg), speed)
    check("n_p", args.n_p)
    check("p", args.p)
    common = {"n_p": args.n_p, "p": args.p}
    out: dict = {}
    if args.problem == 1:
        sol = cptd.solve_problem1(state, (tx, ty), vt, args.formulation, **common)
        out["dubins_lower_bound_s"] = min_time_lower_bound_s(
            x, y, state.theta_rad, tx, ty, vt.v_min_mps, vt.v_max_mps, vt.turn_rate_max_rps
        )
    elif args.problem == 2:
        if args.time_s is None:
            raise UsageError("--time-s: required for --problem 2")
        check("time_s", args.time_s)
        sol = cptd.solve_problem2(state, (tx, ty), vt, args.time_s, args.formulation, **common)
    else:
        check("radius_m", args.radius_m)
        circ = {"ccw": 1, "cw": -1, "auto": 0}[args.circulation]
        sol = cptd.solve_problem3(
            state, (tx, ty), args.radius_m, vt, circ, args.formulation, **common
        )
        out["circulation"] = {1: "ccw", -1: "cw", 0: None}[sol.circulation]
    result = {
        "status": sol.status,
        "time_s": sol.time_s,
        "wall_s": sol.wall_s,
        "formulation": sol.formulation,
        "problem": args.problem,
        "method": sol.method,
        "type": asdict(vt),
        "straight_line_time_s": math.hypot(tx - x, ty - y) / vt.v_max_mps,
        **out,
        "energy": sol.energy,
        "message": sol.message,
        "plan": _plan_json(sol.plan),
    }
    from sitl_bridge.outputs import json_safe

    print(json.dumps(json_safe(result), allow_nan=False))  # valid JSON: no NaN, no Infinity
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``solve``'s options."""
    solve = sub.add_parser(
        "solve",
        help="solve one time-optimal control problem and print one JSON object",
        description=(
            "Solve one of the paper's time-optimal control problems for one vehicle. Frame: "
            "x east, y north (m); heading in compass degrees (0 = north, clockwise). Prints one "
            "JSON object: status (optimal|infeasible|failed), time_s, wall_s, formulation, plan."
        ),
    )
    solve.add_argument("--type", default="type1", help="vehicle type (type1, type2)")
    solve.add_argument(
        "--pose", required=True, metavar="X_M,Y_M,HEADING_DEG,SPEED_MPS", help="start pose"
    )
    solve.add_argument("--target", required=True, metavar="X_M,Y_M", help="target point")
    solve.add_argument(
        "--problem",
        type=int,
        choices=(1, 2, 3),
        default=1,
        help="1: minimum time to the target; 2: minimum energy arriving at --time-s; "
        "3: minimum time onto the circle of --radius-m around the target, tangentially",
    )
    solve.add_argument("--time-s", type=float, help="terminal time for problem 2")
    solve.add_argument("--radius-m", type=float, default=1500.0, help="loiter radius for problem 3")
    solve.add_argument(
        "--circulation",
        choices=("auto", "ccw", "cw"),
        default="auto",
        help="direction around the circle for problem 3 (auto: the faster)",
    )
    solve.add_argument(
        "--formulation",
        choices=("default", "paper"),
        default="default",
        help="default: free switching times, heading-rate pieces, exact integration "
        "(the true optimum of model (1)); paper: Section V-B with Table IV",
    )
    solve.add_argument("--n-p", type=int, default=5, help="paper formulation: pieces (n_p)")
    solve.add_argument("--p", type=int, default=10, help="paper formulation: steps per piece")
    solve.set_defaults(func=cmd_solve)
