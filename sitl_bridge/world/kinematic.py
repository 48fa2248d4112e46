"""The kinematic backend: model (1) under (2)-(3) itself, integrated for all vehicles at once.

Setpoints are held (zero-order hold) between ``apply`` calls, as a real autopilot holds the last
command. The heading lag with its rate limit and the speed lag are integrated by RK4 sub-steps of
at most ``MAX_SUBSTEP_S`` on numpy arrays; altitude follows its setpoint at once (the model is
planar). A failed vehicle keeps flying straight at its last speed, answering nothing. Its
frames are the RK4 sub-steps (``advance`` takes at least one)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from planners.model import VehicleType, compass_deg_to_theta, model1_rates, theta_to_compass_deg
from planners.records import Setpoint, Telemetry
from sitl_bridge.scenario import Scenario
from sitl_bridge.world.base import ScenarioBound, VehicleInit, VehicleTruth

MAX_SUBSTEP_S = 0.025
GRAVITY_MPS2 = 9.80665


class KinematicBackend(ScenarioBound):
    name = "kinematic"
    default_link = "direct"  # model (1) in process: nothing to send over a link by default

    def __init__(self, scenario: Scenario | None = None) -> None:
        self.scenario = scenario
        self._ids: list[int] = []
        self._t = 0.0

    # ------------------------------------------------------------------ capabilities
    @classmethod
    def for_scenario(cls, scenario: Scenario) -> KinematicBackend:
        return cls(scenario)

    @staticmethod
    def check(scenario: Scenario) -> None:
        """Every valid scenario flies on model (1)."""

    @staticmethod
    def warnings(scenario: Scenario) -> list[str]:
        return []

    @staticmethod
    def planning_types(scenario: Scenario) -> dict[int, VehicleType]:
        """The scenario's own types: the backend integrates exactly the model they describe."""
        return {v.id: scenario.vehicle_type(v) for v in scenario.vehicles}

    def reset(self, vehicles: Sequence[VehicleInit]) -> None:
        self._ids = [v.vehicle for v in vehicles]
        self._index = {vid: i for i, vid in enumerate(self._ids)}
        self._x = np.array(
            [[v.x_m, v.y_m, compass_deg_to_theta(v.heading_deg), v.speed_mps] for v in vehicles],
            dtype=float,
        )
        self._alt = np.array([v.altitude_m for v in vehicles], dtype=float)
        self._theta_bar = self._x[:, 2].copy()
        self._v_bar = self._x[:, 3].copy()
        self._alpha_theta = np.array([v.vtype.alpha_theta for v in vehicles])
        self._alpha_v = np.array([v.vtype.alpha_v for v in vehicles])
        self._w = np.array([v.vtype.turn_rate_max_rps for v in vehicles])
        self._vmin = np.array([v.vtype.v_min_mps for v in vehicles])
        self._vmax = np.array([v.vtype.v_max_mps for v in vehicles])
        self._active = np.ones(len(vehicles), dtype=bool)
        self._t = 0.0

    def apply(self, setpoints: Sequence[Setpoint]) -> None:
        for sp in setpoints:
            i = self._index[sp.vehicle]
            if not self._active[i]:
                continue
            self._theta_bar[i] = compass_deg_to_theta(sp.heading_deg)
            self._v_bar[i] = sp.speed_mps
            self._alt[i] = sp.altitude_m

    def _rhs(self, x: np.ndarray) -> np.ndarray:
        """Model (1) under (2)-(3) for all vehicles (the planners' own right-hand side); a
        vehicle that is out keeps its heading and speed."""
        err = (self._theta_bar - x[:, 2] + math.pi) % (2 * math.pi) - math.pi
        xd, yd, rate, dv = model1_rates(
            x[:, 2], x[:, 3], err, self._v_bar, self._alpha_theta, self._alpha_v, self._w,
            self._vmin, self._vmax,
        )  # fmt: skip
        rate = np.where(self._active, rate, 0.0)
        dv = np.where(self._active, dv, 0.0)
        return np.column_stack([xd, yd, rate, dv])

    def advance(self, dt_s: float) -> np.ndarray:
        if not dt_s > 0:
            return np.empty((0, len(self._ids), 2))
        n = max(1, math.ceil(dt_s / MAX_SUBSTEP_S - 1e-9))
        h = dt_s / n
        x = self._x
        track = np.empty((n, len(self._ids), 2))
        for k in range(n):
            k1 = self._rhs(x)
            k2 = self._rhs(x + 0.5 * h * k1)
            k3 = self._rhs(x + 0.5 * h * k2)
            k4 = self._rhs(x + h * k3)
            x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
            track[k] = x[:, :2]
        self._x = x
        self._t += n * h
        return track

    def truth(self) -> list[VehicleTruth]:
        rates = self._rhs(self._x)[:, 2]
        out = []
        for i, vid in enumerate(self._ids):
            theta, v = float(self._x[i, 2]), float(self._x[i, 3])
            w = -float(rates[i])  # compass heading rate (clockwise positive)
            roll = math.atan(v * w / GRAVITY_MPS2)  # a coordinated turn
            out.append(
                VehicleTruth(
                    vid, self._t, float(self._x[i, 0]), float(self._x[i, 1]),
                    float(self._alt[i]), theta_to_compass_deg(theta), v,
                    v * math.sin(theta), v * math.cos(theta), 0.0,
                    roll, 0.0, math.radians(theta_to_compass_deg(theta)),
                    0.0, w * math.sin(roll), w * math.cos(roll),
                    0.5, 1.0, bool(self._active[i]),
                )
            )  # fmt: skip
        return out

    def telemetry(self) -> list[Telemetry]:
        return [t.telemetry() for t in self.truth()]

    def fail(self, vehicle: int) -> None:
        self._active[self._index[vehicle]] = False

    @property
    def time_s(self) -> float:
        return self._t

    @property
    def frame_s(self) -> float:
        return MAX_SUBSTEP_S
