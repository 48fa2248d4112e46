"""Dubins paths (shortest paths of bounded curvature), written for this project.

* :func:`shortest_to_point`: from a pose to a point with free final heading. The shortest path is
  of type CS (turn, then straight) or CC (two turns, when the point is near or inside a turning
  circle) [Bui, Soueres, Boissonnat, Laumond 1994]; all four candidates of each family are
  evaluated and the shortest feasible one is returned.
* :func:`cs_to_circle`: turn then straight to meet a circle tangentially in a given direction of
  circulation (the loiter entry of Problem 3); used as a warm start.

Headings are the paper's theta (radians from +x, counter-clockwise). A turn direction ``s`` is +1
for left (counter-clockwise) and -1 for right.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class DubinsPath:
    """A path of arcs and straights: ``segments`` is a tuple of (kind, turn, length_m) with kind
    'C' (turn = +1 left / -1 right) or 'S' (turn = 0)."""

    segments: tuple[tuple[str, int, float], ...]
    radius_m: float

    @property
    def length_m(self) -> float:
        return float(sum(seg[2] for seg in self.segments))

    @property
    def word(self) -> str:
        return "".join(
            "S" if kind == "S" else ("L" if turn > 0 else "R") for kind, turn, _ in self.segments
        )


def _mod2pi(a: float) -> float:
    return a % TWO_PI


def turn_center(x: float, y: float, theta: float, turn: int, radius: float) -> tuple[float, float]:
    """Centre of the turning circle on side ``turn`` (+1 left, -1 right)."""
    return x - turn * radius * math.sin(theta), y + turn * radius * math.cos(theta)


def _tangent(
    c1: tuple[float, float], r1: float, s1: int, c2: tuple[float, float], r2: float, s2: int
) -> tuple[float, float] | None:
    """Direction (angle) and length of the straight leaving circle 1 (direction s1) and meeting
    circle 2 tangentially in direction s2; None if there is no such tangent."""
    dx, dy = c2[0] - c1[0], c2[1] - c1[1]
    k = s2 * r2 - s1 * r1
    d2 = dx * dx + dy * dy - k * k
    if d2 < 0.0:
        return None
    length = math.sqrt(d2)
    phi = math.atan2(dy, dx) - math.atan2(k, length)
    return phi, length


def cs_to_circle(
    x: float,
    y: float,
    theta: float,
    radius_m: float,
    turn: int,
    cx: float,
    cy: float,
    circle_radius_m: float,
    circulation: int,
) -> DubinsPath | None:
    """Turn on side ``turn`` with ``radius_m``, then straight, meeting the circle (centre cx, cy,
    radius ``circle_radius_m``) tangentially while moving in direction ``circulation`` (+1
    counter-clockwise). With ``circle_radius_m = 0`` this is the CS path to a point."""
    c1 = turn_center(x, y, theta, turn, radius_m)
    tan = _tangent(c1, radius_m, turn, (cx, cy), circle_radius_m, circulation)
    if tan is None:
        return None
    phi, length = tan
    arc = _mod2pi(turn * (phi - theta))
    return DubinsPath((("C", turn, radius_m * arc), ("S", 0, length)), radius_m)


def shortest_to_point(
    x: float, y: float, theta: float, radius_m: float, tx: float, ty: float
) -> DubinsPath:
    """Shortest curvature-bounded path from pose (x, y, theta) to the point (tx, ty), free final
    heading (types CS and CC)."""
    best: DubinsPath | None = None
    r = radius_m
    for s1 in (1, -1):
        cs = cs_to_circle(x, y, theta, r, s1, tx, ty, 0.0, 1)
        if cs is not None and (best is None or cs.length_m < best.length_m):
            best = cs
        # CC: arc on circle 1 (direction s1) to a tangency point m, then arc on circle 2
        # (direction -s1, centre c2 with |c2 - c1| = 2r and |c2 - P| = r) through P.
        c1 = turn_center(x, y, theta, s1, r)
        for c2 in _circle_intersections(c1, 2.0 * r, (tx, ty), r):
            mx, my = 0.5 * (c1[0] + c2[0]), 0.5 * (c1[1] + c2[1])
            heading_m = math.atan2(my - c1[1], mx - c1[0]) + s1 * 0.5 * math.pi
            arc1 = _mod2pi(s1 * (heading_m - theta))
            s2 = -s1
            heading_p = math.atan2(ty - c2[1], tx - c2[0]) + s2 * 0.5 * math.pi
            arc2 = _mod2pi(s2 * (heading_p - heading_m))
            cc = DubinsPath((("C", s1, r * arc1), ("C", s2, r * arc2)), r)
            if best is None or cc.length_m < best.length_m:
                best = cc
    if best is None:  # pragma: no cover - CS exists whenever P is outside a circle; CC otherwise
        raise RuntimeError("no Dubins path found")
    return best


def _circle_intersections(
    c1: tuple[float, float], r1: float, c2: tuple[float, float], r2: float
) -> list[tuple[float, float]]:
    dx, dy = c2[0] - c1[0], c2[1] - c1[1]
    d = math.hypot(dx, dy)
    if d == 0.0 or d > r1 + r2 or d < abs(r1 - r2):
        return []
    a = (r1 * r1 - r2 * r2 + d * d) / (2.0 * d)
    h = math.sqrt(max(r1 * r1 - a * a, 0.0))
    mx, my = c1[0] + a * dx / d, c1[1] + a * dy / d
    return [(mx - h * dy / d, my + h * dx / d), (mx + h * dy / d, my - h * dx / d)]


def min_time_lower_bound_s(
    x: float,
    y: float,
    theta: float,
    tx: float,
    ty: float,
    v_min_mps: float,
    v_max_mps: float,
    turn_rate_max_rps: float,
) -> float:
    """A lower bound on Problem 1's time under model (1) with (2)-(3): at any speed the curvature
    is at most turn_rate_max / v_min, and no speed exceeds v_max."""
    path = shortest_to_point(x, y, theta, v_min_mps / turn_rate_max_rps, tx, ty)
    return path.length_m / v_max_mps
