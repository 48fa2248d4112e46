"""Per-vehicle action to setpoint (Table II): cooperative move, loiter, straight.

Every function returns the model-(1) commands (theta_bar in radians, v_bar in m/s) for the
vehicle's current state; the strategy turns them into compass-degree setpoints."""

from __future__ import annotations

import math
from dataclasses import dataclass

from planners.model import RatePlan, State, VehicleType, wrap_pi

CIRCLE_GAIN = 3.0  # how hard the vector field pulls onto the circle (per radius of error)
HEADING_GAIN_PER_S = 0.5  # heading-error feedback while following the circle


@dataclass(frozen=True)
class Circle:
    """A loiter circle; ``circulation`` +1 counter-clockwise, -1 clockwise."""

    x_m: float
    y_m: float
    radius_m: float
    circulation: int


def follow_plan(
    plan: RatePlan, state: State, vt: VehicleType, t_s: float, hold_s: float = 0.0
) -> tuple[float, float]:
    """Fly a plan's heading rate. With a continuously updated command, theta_bar = theta +
    omega / alpha_theta makes model (1) turn at exactly the planned rate. A command held for
    ``hold_s`` (the control period) decays inside the hold, and the rate limit clips its start,
    so the lead is chosen (:func:`held_heading_lead`) to turn the heading by exactly omega * h
    over the hold."""
    omega, v_bar = plan.control_at(t_s + 0.5 * hold_s)
    return state.theta_rad + held_heading_lead(omega, vt, hold_s), v_bar


def held_heading_lead(omega_rps: float, vt: VehicleType, hold_s: float) -> float:
    """theta_bar - theta for a command held ``hold_s`` under model (1) with the rate limit, so
    that the heading turns by omega * hold_s over the hold."""
    a, w = vt.alpha_theta, vt.turn_rate_max_rps
    if hold_s <= 0.0:
        return omega_rps / a
    sign = 1.0 if omega_rps >= 0 else -1.0
    om = min(abs(omega_rps), w)
    target = om * hold_s
    lead = target / -math.expm1(-a * hold_s)  # no saturation
    if a * lead <= w:
        return sign * lead
    if om >= w * (1 - 1e-12):
        return sign * (w / a + w * hold_s)  # saturated for the whole hold

    def turned(e0: float) -> float:  # heading change over the hold from an initial error e0
        t_sat = (e0 - w / a) / w
        if t_sat >= hold_s:
            return w * hold_s
        return e0 - (w / a) * math.exp(-a * (hold_s - t_sat))

    lo, hi = w / a, w / a + w * hold_s
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if turned(mid) < target:
            lo = mid
        else:
            hi = mid
    return sign * 0.5 * (lo + hi)


def follow_circle(circle: Circle, state: State, vt: VehicleType) -> tuple[float, float]:
    """Follow the circle at v_min by feedback: a vector field toward the circle's tangent, the
    circle's own turn rate as feed-forward, the rate held within the type's limit."""
    dx, dy = state.x_m - circle.x_m, state.y_m - circle.y_m
    dist = math.hypot(dx, dy)
    gamma = math.atan2(dy, dx)
    s = circle.circulation
    err = (dist - circle.radius_m) / circle.radius_m
    course = gamma + s * (0.5 * math.pi + math.atan(CIRCLE_GAIN * err))
    w = vt.turn_rate_max_rps
    ff = s * state.speed_mps / max(dist, 1.0)
    rate = ff + HEADING_GAIN_PER_S * wrap_pi(course - state.theta_rad)
    rate = min(max(rate, -w), w)
    return state.theta_rad + rate / vt.alpha_theta, vt.v_min_mps


def fly_straight(state: State, vt: VehicleType) -> tuple[float, float]:
    """Unallocated: straight on, at minimum speed (the paper's terminal condition)."""
    return state.theta_rad, vt.v_min_mps


TERMINAL_GAIN_PER_S = 2.0  # course-error feedback while homing


def terminal_homing(
    state: State, vt: VehicleType, point: tuple[float, float], time_to_go_s: float, config
) -> float | None:
    """Terminal guidance: in the last ``config.terminal_s`` before the group's time, fly the
    course to the target (pursuit: a heading rate proportional to the bearing error, within
    the type's limit) so that a plan the airframe could not follow exactly (bank-angle lag,
    speed lost in a turn) does not show in the miss. None (follow the plan) outside that
    window, or when the target is more than ``config.terminal_max_error_deg`` off the nose
    (a pass that would need a turn is the plan's to fly). The speed stays the plan's: the
    speed lag is too slow to matter in the last seconds.

    A vehicle running late (the airframe slower than its model) is still short of the target
    when the group's time comes: its time to go is then the range over its speed, so homing
    goes on to the pass instead of ending at the group's time."""
    dx, dy = point[0] - state.x_m, point[1] - state.y_m
    time_to_go_s = max(time_to_go_s, math.hypot(dx, dy) / max(state.speed_mps, 1.0))
    if not time_to_go_s <= config.terminal_s:
        return None
    bearing = math.atan2(dy, dx)
    err = wrap_pi(bearing - state.theta_rad)
    if abs(err) > math.radians(config.terminal_max_error_deg):
        return None
    w = vt.turn_rate_max_rps
    rate = min(max(TERMINAL_GAIN_PER_S * err, -w), w)
    return state.theta_rad + held_heading_lead(rate, vt, config.control_period_s)
