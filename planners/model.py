"""The paper's simplified vehicle model (1) with constraints (2)-(3), and the records that cross
the planner boundary.

Frames: planners work in the local frame (x east, y north, metres) with the paper's heading angle
``theta`` (radians from +x, counter-clockwise). Scenario files and MAVLink use compass degrees
(0 = north, clockwise). :func:`compass_deg_to_theta` and :func:`theta_to_compass_deg` are the only
conversions; nothing else converts.

Integration. Model (1) is integrated in two ways, both without the RK4-on-lag divergence that the
paper's coarse step invites:

* :func:`propagate_piece` integrates one piece of constant heading *rate* ``omega`` and constant
  speed command ``v_bar`` exactly (closed form: the speed lag is a linear first-order system, the
  heading is linear in time and the position integral of ``(a + b e^{-alpha t}) e^{i(theta +
  omega t)}`` is elementary). It is written once over an ``ops`` namespace so the same formula is
  used by CasADi (symbolic, inside the optimiser) and numpy (numeric).
* :func:`simulate` is a fine fixed-step RK4 of model (1) itself, with any control law
  ``u(t, x) -> (theta_bar, v_bar)``, used to re-simulate solutions and for checks.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class VehicleType:
    """Physical parameters of model (1) for one kind of vehicle, in SI units."""

    name: str
    alpha_theta: float  # 1/s, heading lag
    alpha_v: float  # 1/s, speed lag
    v_min_mps: float
    v_max_mps: float
    turn_rate_max_dps: float
    airframe: str = "f16"

    @property
    def turn_rate_max_rps(self) -> float:
        return math.radians(self.turn_rate_max_dps)

    def min_turn_radius_m(self, speed_mps: float | None = None) -> float:
        """Radius of a full-rate turn at ``speed_mps`` (default: v_min, the tightest)."""
        v = self.v_min_mps if speed_mps is None else speed_mps
        return v / self.turn_rate_max_rps

    def params(self) -> np.ndarray:
        """The numeric parameter vector the CasADi problems take."""
        return np.array(
            [self.alpha_theta, self.alpha_v, self.v_min_mps, self.v_max_mps, self.turn_rate_max_rps]
        )


# Table III of the paper, speeds converted from km/s to m/s.
TYPE1 = VehicleType("type1", 1.0, 0.21, 121.0, 148.0, 20.0)
TYPE2 = VehicleType("type2", 1.2, 0.15, 121.0, 148.0, 20.0)
BUILTIN_TYPES: dict[str, VehicleType] = {TYPE1.name: TYPE1, TYPE2.name: TYPE2}


@dataclass(frozen=True)
class State:
    """State of model (1): position (m), heading theta (rad, from +x CCW), speed (m/s)."""

    x_m: float
    y_m: float
    theta_rad: float
    speed_mps: float

    def as_array(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.theta_rad, self.speed_mps])


def compass_deg_to_theta(heading_deg: float) -> float:
    """Compass heading (deg, 0 = north, clockwise) to the paper's theta (rad, from +x, CCW)."""
    return wrap_pi(math.radians(90.0 - heading_deg))


def theta_to_compass_deg(theta_rad: float) -> float:
    """The paper's theta (rad, from +x, CCW) to compass heading in [0, 360)."""
    return (90.0 - math.degrees(theta_rad)) % 360.0


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % TWO_PI - math.pi


# --------------------------------------------------------------------------- exact pieces

NUMPY_OPS = SimpleNamespace(
    sin=np.sin,
    cos=np.cos,
    exp=np.exp,
    where=np.where,
    fabs=np.abs,
)

# the same for Python floats (a plan's end state: numpy's scalar calls cost 20 times more)
MATH_OPS = SimpleNamespace(
    sin=math.sin,
    cos=math.cos,
    exp=math.exp,
    where=lambda cond, a, b: a if cond else b,
    fabs=abs,
)

_SINC_EPS = 1e-4


def _sinc(z, ops):
    """sin(z)/z, with a series near 0 and no division by zero in either branch (so that the
    unselected branch of a CasADi if_else has a finite derivative too)."""
    small = ops.fabs(z) < _SINC_EPS
    z_safe = ops.where(small, 1.0, z)
    return ops.where(small, 1.0 - z * z / 6.0, ops.sin(z_safe) / z_safe)


def lag_response(value, command, alpha, t, ops=NUMPY_OPS):
    """Model (1)'s first-order lags, exactly: a state (heading or speed) that starts at ``value``
    under a constant ``command`` with the lag constant ``alpha`` (1/s), after ``t`` seconds
    (numpy or CasADi via ``ops``). The one written-out solution of the lags in the planners."""
    return command + (value - command) * ops.exp(-alpha * t)


def propagate_piece(x, y, theta, v, omega, v_bar, tau, alpha_v, ops=NUMPY_OPS):
    """Exact solution of model (1) over a piece of duration ``tau`` in which the heading rate is
    ``omega`` (so theta_bar = theta + omega / alpha_theta) and the speed command is ``v_bar``.

    Returns (x, y, theta, v) at the end of the piece. Works element-wise on numpy arrays and on
    CasADi expressions (pass ``ops`` with casadi's functions)."""
    z = omega * tau
    s1 = _sinc(z, ops)  # sin(z)/z
    c1 = ops.sin(0.5 * z) * _sinc(0.5 * z, ops)  # (1 - cos z)/z
    ct, st = ops.cos(theta), ops.sin(theta)
    # Steady part v_bar * int e^{i(theta + omega t)} dt
    ar = tau * (s1 * ct - c1 * st)
    ai = tau * (s1 * st + c1 * ct)
    # Transient part b * int e^{(-alpha + i omega) t} e^{i theta} dt
    b = v - v_bar
    decay = ops.exp(-alpha_v * tau)
    p = decay * ops.cos(z) - 1.0
    q = decay * ops.sin(z)
    den = alpha_v * alpha_v + omega * omega
    gr = (-alpha_v * p + omega * q) / den
    gi = (-omega * p - alpha_v * q) / den
    x1 = x + v_bar * ar + b * (gr * ct - gi * st)
    y1 = y + v_bar * ai + b * (gr * st + gi * ct)
    return x1, y1, theta + z, lag_response(v, v_bar, alpha_v, tau, ops)


def piece_energy(v, omega, v_bar, tau, alpha_v, v_min, v_max, omega_max, ops=NUMPY_OPS):
    """Exact energy of one piece: int (omega/omega_max)^2 + ((v - v_min)/(v_max - v_min))^2 dt.

    This is the project's energy function for Problem 2 (dimension: seconds): the first term is
    turning effort (load factor), the second the speed held above the minimum (drag); both are
    normalised so neither dominates by units."""
    dv = v_max - v_min
    a = v_bar - v_min
    b = v - v_bar
    e1 = ops.exp(-alpha_v * tau)
    speed = (
        a * a * tau + 2.0 * a * b * (1.0 - e1) / alpha_v + b * b * (1.0 - e1 * e1) / (2.0 * alpha_v)
    )
    return (omega / omega_max) ** 2 * tau + speed / (dv * dv)


@dataclass(frozen=True)
class RatePlan:
    """Open-loop plan in the default formulation: pieces of constant heading rate and speed
    command, starting at ``t0_s``."""

    t0_s: float
    omega_rps: tuple[float, ...]
    v_bar_mps: tuple[float, ...]
    tau_s: tuple[float, ...]

    @property
    def duration_s(self) -> float:
        return float(sum(self.tau_s))

    def control_at(self, t_s: float) -> tuple[float, float]:
        """(heading rate, speed command) at absolute time ``t_s`` (held after the end)."""
        t = t_s - self.t0_s
        for omega, vb, tau in zip(self.omega_rps, self.v_bar_mps, self.tau_s, strict=True):
            if t < tau:
                return omega, vb
            t -= tau
        return 0.0, self.v_bar_mps[-1]

    def after(self, t_s: float) -> RatePlan:
        """The part of the plan still to fly at absolute time ``t_s``, starting then."""
        om, vb, tau = [], [], []
        elapsed = t_s - self.t0_s
        for o, v, d in zip(self.omega_rps, self.v_bar_mps, self.tau_s, strict=True):
            if elapsed >= d:
                elapsed -= d
                continue
            om.append(o)
            vb.append(v)
            tau.append(d - max(elapsed, 0.0))
            elapsed = 0.0
        return RatePlan(t_s, tuple(om), tuple(vb), tuple(tau))

    def final_state(self, start: State, vtype: VehicleType) -> State:
        x, y, th, v = start.x_m, start.y_m, start.theta_rad, start.speed_mps
        for omega, vb, tau in zip(self.omega_rps, self.v_bar_mps, self.tau_s, strict=True):
            x, y, th, v = propagate_piece(
                float(x), float(y), float(th), float(v), float(omega), float(vb), float(tau),
                float(vtype.alpha_v), MATH_OPS,
            )  # fmt: skip
        return State(float(x), float(y), float(th), float(v))


@dataclass(frozen=True)
class CommandPlan:
    """Open-loop plan in the paper's formulation: piecewise-constant heading and speed commands
    (theta_bar, v_bar), each held for ``dt_piece_s``, starting at ``t0_s``."""

    t0_s: float
    theta_bar_rad: tuple[float, ...]
    v_bar_mps: tuple[float, ...]
    dt_piece_s: float

    @property
    def duration_s(self) -> float:
        return self.dt_piece_s * len(self.theta_bar_rad)

    def command_at(self, t_s: float) -> tuple[float, float]:
        k = int((t_s - self.t0_s) // self.dt_piece_s)
        k = min(max(k, 0), len(self.theta_bar_rad) - 1)
        return self.theta_bar_rad[k], self.v_bar_mps[k]


# --------------------------------------------------------------------------- fine simulation

ControlLaw = Callable[[float, np.ndarray], tuple[float, float]]


def model1_rates(theta, v, heading_error, v_bar, alpha_theta, alpha_v, w_max, v_min, v_max):
    """Model (1) under (2)-(3), element-wise on numpy arrays (many vehicles at once):
    (x_dot, y_dot, theta_dot, v_dot) for heading ``theta``, speed ``v``, heading error
    ``heading_error`` = wrap(theta_bar - theta) and speed command ``v_bar``. The heading rate is
    saturated at the turn-rate limit ``w_max`` (3) and the speed command clipped to
    [v_min, v_max] (2). The one written-out right-hand side of model (1) in the project's
    planners; backends and tools can call it with their own arrays."""
    rate = np.clip(alpha_theta * heading_error, -w_max, w_max)
    vb = np.clip(v_bar, v_min, v_max)
    return v * np.cos(theta), v * np.sin(theta), rate, alpha_v * (vb - v)


def model_rhs(x: np.ndarray, theta_bar: float, v_bar: float, vtype: VehicleType) -> np.ndarray:
    """Right-hand side of model (1) under (2)-(3) for one state (:func:`model1_rates`)."""
    return np.array(
        model1_rates(
            x[2],
            x[3],
            wrap_pi(theta_bar - x[2]),
            v_bar,
            vtype.alpha_theta,
            vtype.alpha_v,
            vtype.turn_rate_max_rps,
            vtype.v_min_mps,
            vtype.v_max_mps,
        ),
        dtype=float,
    )


def simulate(
    start: State,
    vtype: VehicleType,
    control: ControlLaw,
    duration_s: float,
    dt_s: float = 0.01,
    t0_s: float = 0.0,
    breakpoints_s: tuple[float, ...] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-step RK4 of model (1) with the control law evaluated at every stage.

    The control law ``u(t, x)`` may be discontinuous in time at ``breakpoints_s`` (absolute
    times, e.g. a plan's switching times): steps end exactly there, and within a step ``t`` is
    the step's midpoint, so a piecewise-constant law is never sampled across a switch.
    Returns (times, states) with states of shape (n, 4): x, y, theta, v."""
    end = t0_s + duration_s
    marks = sorted({t0_s, end, *(b for b in breakpoints_s if t0_s < b < end)})
    times = [t0_s]
    for a, b in itertools.pairwise(marks):
        n = max(1, math.ceil((b - a) / dt_s - 1e-9))
        times.extend(a + (b - a) * np.arange(1, n + 1) / n)
    ts = np.array(times)
    xs = np.empty((len(ts), 4))
    x = start.as_array()
    xs[0] = x

    for k in range(len(ts) - 1):
        h = ts[k + 1] - ts[k]
        tm = ts[k] + 0.5 * h

        def f(s: np.ndarray, tm: float = tm) -> np.ndarray:
            tb, vb = control(tm, s)
            return model_rhs(s, tb, vb, vtype)

        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        xs[k + 1] = x
    return ts, xs


def plan_breakpoints(plan: RatePlan | CommandPlan) -> tuple[float, ...]:
    """Absolute times at which a plan's controls switch."""
    if isinstance(plan, RatePlan):
        return tuple(plan.t0_s + float(t) for t in np.cumsum(plan.tau_s))
    return tuple(plan.t0_s + plan.dt_piece_s * k for k in range(1, len(plan.theta_bar_rad) + 1))


def resimulate(
    plan: RatePlan | CommandPlan, start: State, vtype: VehicleType, dt_s: float = 0.01
) -> tuple[np.ndarray, np.ndarray]:
    """Re-simulate a plan's controls with the fine fixed-step integrator, from ``plan.t0_s``
    to the end of the plan."""
    law = (
        rate_plan_control(plan, vtype) if isinstance(plan, RatePlan) else command_plan_control(plan)
    )
    return simulate(start, vtype, law, plan.duration_s, dt_s, plan.t0_s, plan_breakpoints(plan))


def rate_plan_control(plan: RatePlan, vtype: VehicleType) -> ControlLaw:
    """The model-(1) control law of a :class:`RatePlan`: theta_bar = theta + omega / alpha_theta
    (so that theta_dot = omega exactly), v_bar as planned."""

    def law(t: float, x: np.ndarray) -> tuple[float, float]:
        omega, vb = plan.control_at(t)
        return x[2] + omega / vtype.alpha_theta, vb

    return law


def command_plan_control(plan: CommandPlan) -> ControlLaw:
    def law(t: float, x: np.ndarray) -> tuple[float, float]:
        return plan.command_at(t)

    return law
