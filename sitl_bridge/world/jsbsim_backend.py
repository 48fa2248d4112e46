"""JSBSim backend: every vehicle is its own headless ``jsbsim.FGFDMExec`` flying the wheel's F-16
(used in place from ``jsbsim.get_default_root_dir()``) under our autopilot
(:mod:`sitl_bridge.world.autopilot`), stepped at 120 Hz.

Local frame: x east, y north (metres) around an origin given in the constructor; positions are
converted to and from geodetic latitude/longitude with a flat-earth (local tangent plane)
approximation using the WGS-84 radii of curvature at the origin.

Configuration. The autopilot follows model (1) as a reference model (see
:mod:`sitl_bridge.world.autopilot`); its parameters and the fuel load are read from
``aircraft/<airframe>.yaml`` of each vehicle's type (section ``reference_model``, written by
``sitl-bridge identify``), so every vehicle flies exactly the configuration that was identified.
:func:`~sitl_bridge.airframes.identified_vehicle_type` gives the identified model (1) parameters
as a :class:`~planners.model.VehicleType` for planners flying this backend.

Capabilities (:mod:`sitl_bridge.world.base`): planners fly the envelope identified for each
vehicle's airframe over the altitude band its type flies at (:meth:`JSBSimBackend.planning_types`);
a scenario must start its vehicles within their airframe's altitude limits and have a control
period of whole frames (:meth:`JSBSimBackend.check`). ``jsbsim`` itself is imported only when an
aircraft is made, so the planner side can ask for the envelope without loading it."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from planners.model import BUILTIN_TYPES, VehicleType
from planners.records import Setpoint, Telemetry
from sitl_bridge.airframes import (
    AirframeError,
    describe_path,
    identified_vehicle_type,
    load_identified,
    user_aircraft_dir,
)
from sitl_bridge.frames import FlatEarth
from sitl_bridge.scenario import (
    DEFAULT_ALTITUDE_NOTE,
    Scenario,
    ScenarioError,
    default_altitude_m,
    short_repr,
)
from sitl_bridge.world.autopilot import FT, AutopilotGains, F16Autopilot, ReferenceModel
from sitl_bridge.world.base import ScenarioBound, VehicleInit, VehicleTruth

if TYPE_CHECKING:
    import jsbsim

__all__ = [
    "JSBSIM_MARGIN_ABOVE_M",
    "JSBSIM_MARGIN_BELOW_M",
    "JSBSIM_MIN_ALTITUDE_M",
    "JSBSimBackend",
    "altitude_limits",
    "identified_vehicle_type",
    "load_fuel_lbs",
    "load_reference",
]

RATE_HZ = 120
FUEL_EMPTY_LBS = 5.0  # below this the engine is about to starve: the vehicle is lost
JSBSIM_MARGIN_BELOW_M = 500.0  # below the identified altitude band
JSBSIM_MARGIN_ABOVE_M = 1500.0  # above it (the default altitudes of 15 vehicles fit)
JSBSIM_MIN_ALTITUDE_M = 300.0  # the autopilot holds altitude within ~30 m; keep clear of terrain


def altitude_limits(airframe: str) -> tuple[float, float] | None:
    """The altitudes (m) a vehicle of ``airframe`` may start at on JSBSim: the band its
    configuration was identified over (``altitudes_m`` of ``aircraft/<airframe>.yaml``) widened
    by :data:`JSBSIM_MARGIN_BELOW_M` below and :data:`JSBSIM_MARGIN_ABOVE_M` above, never below
    :data:`JSBSIM_MIN_ALTITUDE_M`. None when the file gives no band."""
    band = [float(a) for a in load_identified(airframe).get("altitudes_m", ()) or ()]
    if not band:
        return None
    low = max(min(band) - JSBSIM_MARGIN_BELOW_M, JSBSIM_MIN_ALTITUDE_M)
    return low, max(band) + JSBSIM_MARGIN_ABOVE_M


def load_reference(config: str = "f16") -> ReferenceModel:
    """The autopilot's reference model as identified for ``config`` (``reference_model`` in
    ``aircraft/<config>.yaml``)."""
    r = load_identified(config)["reference_model"]
    try:
        return _reference(r)
    except (TypeError, ValueError) as exc:
        raise AirframeError(f"aircraft/{config}.yaml: reference_model: {exc}") from None


def _reference(r: dict) -> ReferenceModel:
    return ReferenceModel(
        alpha_theta=float(r["alpha_theta"]),
        alpha_v=float(r["alpha_v"]),
        turn_rate_max_dps=float(r["turn_rate_max_dps"]),
        v_min_mps=float(r["v_min_mps"]),
        v_max_mps=float(r["v_max_mps"]),
        schedule_speeds_mps=tuple(float(x) for x in r.get("schedule_speeds_mps", ())),
        schedule_altitudes_m=tuple(float(x) for x in r.get("schedule_altitudes_m", ())),
        schedule_rates_dps=tuple(
            tuple(float(x) for x in row) for row in r.get("schedule_rates_dps", ())
        ),
    )


def load_fuel_lbs(config: str = "f16") -> float | None:
    """Fuel per internal tank the configuration was identified with (None: the file's)."""
    fuel = load_identified(config).get("fuel_lbs_per_internal_tank")
    return None if fuel is None else float(fuel)


def new_f16(root_dir: str | None = None) -> jsbsim.FGFDMExec:
    """A headless FGFDMExec with the wheel's F-16 loaded, 120 Hz."""
    os.environ.setdefault("JSBSIM_DEBUG", "0")  # no start-up banner
    import jsbsim  # here: the capabilities above do not need it

    fdm = jsbsim.FGFDMExec(root_dir or jsbsim.get_default_root_dir())
    fdm.set_debug_level(0)
    fdm.load_model("f16")
    fdm.set_dt(1.0 / RATE_HZ)
    return fdm


def init_f16(
    fdm: jsbsim.FGFDMExec,
    lat_deg: float,
    lon_deg: float,
    altitude_m: float,
    heading_deg: float,
    speed_mps: float,
    fuel_lbs: float | None = None,
) -> float:
    """Initial conditions (ic/ properties, run_ic), engine running, gear up, fly-by-wire override
    on, trimmed wings-level. ``fuel_lbs``: contents of each of the two internal tanks (the file
    has 1500 lbs each). Returns the trimmed throttle command."""
    fdm["ic/lat-geod-deg"] = lat_deg
    fdm["ic/long-gc-deg"] = lon_deg
    fdm["ic/h-sl-ft"] = altitude_m / FT
    fdm["ic/vt-fps"] = speed_mps / FT
    fdm["ic/psi-true-deg"] = heading_deg
    fdm["ic/gamma-deg"] = 0.0
    fdm["ic/phi-deg"] = 0.0
    fdm["ic/alpha-deg"] = 4.0
    fdm["gear/gear-cmd-norm"] = 0.0
    fdm["gear/gear-pos-norm"] = 0.0
    if fuel_lbs is not None:
        for k in (0, 1):
            fdm[f"propulsion/tank[{k}]/contents-lbs"] = fuel_lbs
    fdm.run_ic()
    fdm.get_propulsion().init_running(-1)
    fdm["fcs/throttle-cmd-norm"] = 0.2
    fdm["fcs/fbw-override"] = 1.0
    import jsbsim

    try:
        fdm["simulation/do_simple_trim"] = 1  # longitudinal trim: alpha, pitch trim, throttle
    except jsbsim.TrimFailureError:
        fdm.run_ic()  # untrimmed start; the autopilot captures it within a few seconds
        fdm.get_propulsion().init_running(-1)
        fdm["fcs/throttle-cmd-norm"] = 0.2
    return float(fdm["fcs/throttle-cmd-norm"])


class _Vehicle:
    __slots__ = ("ap", "crashed", "fdm", "fuel0_lbs", "init", "nodes")

    def __init__(self, init: VehicleInit, fdm: jsbsim.FGFDMExec, ap: F16Autopilot):
        self.init = init
        self.fdm = fdm
        self.ap = ap
        self.crashed = False
        pm = fdm.get_property_manager()
        self.nodes = tuple(
            pm.get_node(n)
            for n in (
                "position/lat-geod-deg",
                "position/long-gc-deg",
                "position/h-sl-meters",
                "flight-path/psi-gt-rad",
                "velocities/vt-fps",
                "position/h-agl-ft",
                "propulsion/total-fuel-lbs",
                "velocities/v-north-fps",
                "velocities/v-east-fps",
                "velocities/v-down-fps",
                "attitude/phi-rad",
                "attitude/theta-rad",
                "attitude/psi-rad",
                "velocities/p-rad_sec",
                "velocities/q-rad_sec",
                "velocities/r-rad_sec",
                "fcs/throttle-cmd-norm",
            )
        )
        self.fuel0_lbs = max(self.nodes[6].get_double_value(), 1e-9)


class JSBSimBackend(ScenarioBound):
    """The Backend protocol (:mod:`sitl_bridge.world.base`) over JSBSim F-16s.

    Each vehicle flies the identified configuration named by its type's ``airframe``
    (``aircraft/<airframe>.yaml``): the autopilot's reference model (the model (1) parameters it
    makes the airframe follow) and the fuel load it was identified with. ``reference`` and
    ``fuel_lbs`` (per internal tank), when given, override those for every vehicle. Speed
    setpoints are clipped to the vehicle's reference speed range."""

    name = "jsbsim"
    default_link = "mavlink"  # the project's purpose: real aircraft behind a real link

    def __init__(
        self,
        origin_lat_deg: float = -33.95,
        origin_lon_deg: float = 151.18,
        gains: AutopilotGains | None = None,
        reference: ReferenceModel | None = None,
        fuel_lbs: float | None = None,
        root_dir: str | None = None,
        scenario: Scenario | None = None,
    ) -> None:
        self.scenario = scenario
        self.frame = FlatEarth(origin_lat_deg, origin_lon_deg)
        self.gains = gains or AutopilotGains()
        self.reference = reference
        self.fuel_lbs = fuel_lbs
        self.root_dir = root_dir
        self._vehicles: list[_Vehicle] = []
        self._by_id: dict[int, _Vehicle] = {}
        self._frames = 0
        # airframe -> what its identification file gave (read once: parsing it takes ~40 ms)
        self._identified: dict[str, dict[str, Any]] = {}

    # ------------------------------------------------------------------ capabilities
    @classmethod
    def for_scenario(cls, scenario: Scenario) -> JSBSimBackend:
        return cls(scenario.origin.lat_deg, scenario.origin.lon_deg, scenario=scenario)

    @staticmethod
    def check(scenario: Scenario) -> None:
        """The control period is a whole number of 120 Hz frames, and every vehicle starts
        within its airframe's altitude limits (:func:`altitude_limits`)."""
        period = scenario.planner.control_period_s
        frame_s = 1.0 / RATE_HZ
        frames = period / frame_s
        if abs(frames - round(frames)) > 1e-6 * max(1.0, frames):
            raise ScenarioError(
                scenario.source,
                "planner.control_period_s",
                f"on jsbsim must be a whole number of 1/120 s frames (e.g. "
                f"{max(1, round(frames))} frames = {max(1, round(frames)) * frame_s:.6g} s), "
                f"got {short_repr(period)}",
            )
        for i, v in enumerate(scenario.vehicles):
            airframe = scenario.vehicle_type(v).airframe
            try:
                limits = altitude_limits(airframe)
            except AirframeError:
                continue  # reported by the airframe checks
            if limits is not None and not limits[0] <= v.altitude_m <= limits[1]:
                raise ScenarioError(
                    scenario.source,
                    f"vehicles[{i}].altitude_m",
                    f"on jsbsim must be {limits[0]:g}..{limits[1]:g} m (aircraft/{airframe}"
                    f".yaml's identified band, {JSBSIM_MARGIN_BELOW_M:g} m below to "
                    f"{JSBSIM_MARGIN_ABOVE_M:g} m above it), got {short_repr(v.altitude_m)}"
                    + (DEFAULT_ALTITUDE_NOTE if v.altitude_m == default_altitude_m(i) else ""),
                )

    @staticmethod
    def warnings(scenario: Scenario) -> list[str]:
        """One line per airframe configuration some of whose vehicles fly outside the altitude
        band it was identified over (its envelope is extrapolated there)."""
        out: dict[str, list[tuple[int, float]]] = {}
        for v in scenario.vehicles:
            out.setdefault(scenario.vehicle_type(v).airframe, []).append((v.id, v.altitude_m))
        lines = []
        for airframe, vehicles in sorted(out.items()):
            band = [float(a) for a in load_identified(airframe).get("altitudes_m", ())]
            if not band:
                continue
            lo, hi = min(band), max(band)
            outside = [(i, h) for i, h in vehicles if not lo - 50.0 <= h <= hi + 50.0]
            if outside:
                ids = ", ".join(str(i) for i, _ in outside)
                alts = [h for _, h in outside]
                lines.append(
                    f"vehicles {ids} fly at {min(alts):g}-{max(alts):g} m, outside the "
                    f"{lo:g}-{hi:g} m band {describe_path(airframe)} was identified over (its "
                    f"turn envelope is extrapolated there); to identify it there (written to "
                    f"{user_aircraft_dir()}, which the backend reads first): sitl-bridge "
                    f"identify f16 --altitudes ... --out "
                    f"{user_aircraft_dir() / (airframe + '.yaml')}"
                )
        return lines

    @staticmethod
    def planning_types(scenario: Scenario) -> dict[int, VehicleType]:
        """The envelope identified for the vehicle's airframe (``aircraft/<airframe>.yaml``) over
        the altitude band the vehicles of its type fly at, unless the scenario file gives that
        type's values (then they are what it asks for)."""
        bands: dict[str, tuple[float, float]] = {}
        for v in scenario.vehicles:
            lo, hi = bands.get(v.type, (v.altitude_m, v.altitude_m))
            bands[v.type] = (min(lo, v.altitude_m), max(hi, v.altitude_m))
        types: dict[int, VehicleType] = {}
        for v in scenario.vehicles:
            vt = scenario.vehicle_type(v)
            if BUILTIN_TYPES.get(vt.name) == vt:
                vt = identified_vehicle_type(vt.airframe, band_m=bands[v.type])
            elif v.type in scenario.identified_types:
                vt = identified_vehicle_type(vt.airframe, vt.name, band_m=bands[v.type])
            types[v.id] = vt
        return types

    def configuration(self, airframe: str) -> tuple[ReferenceModel, float | None]:
        """The reference model and fuel load (per internal tank) a vehicle of ``airframe``
        flies with."""
        got = self._identified.get(airframe)
        if got is None:  # (each file read once a backend: reset and the link both ask)
            load_identified(airframe)  # checked: AirframeError when it is not usable
            got = self._identified[airframe] = {}

        def memo(key: str, load):  # None is a valid fuel answer (the file's own load)
            if key not in got:
                got[key] = load(airframe)
            return got[key]

        ref = self.reference if self.reference is not None else memo("reference", load_reference)
        fuel = self.fuel_lbs if self.fuel_lbs is not None else memo("fuel_lbs", load_fuel_lbs)
        return ref, fuel

    def accepted_limits(self, vtype: VehicleType) -> tuple[float, float, float]:
        """What the autopilot's reference model of ``vtype``'s airframe flies."""
        ref = self.configuration(vtype.airframe)[0]
        return ref.v_min_mps, ref.v_max_mps, ref.turn_rate_max_dps

    # ------------------------------------------------------------------ protocol
    def reset(self, vehicles: Sequence[VehicleInit]) -> None:
        self._vehicles = []
        configs = {a: self.configuration(a) for a in {vi.vtype.airframe for vi in vehicles}}
        for vi in vehicles:
            ref, fuel = configs[vi.vtype.airframe]
            fdm = new_f16(self.root_dir)
            lat, lon = self.frame.to_latlon(vi.x_m, vi.y_m)
            thr = init_f16(fdm, lat, lon, vi.altitude_m, vi.heading_deg, vi.speed_mps, fuel)
            ap = F16Autopilot(fdm, self.gains, 1.0 / RATE_HZ, ref)
            ap.capture(0.0, thr)
            ap.set_setpoint(math.radians(vi.heading_deg), vi.speed_mps, vi.altitude_m)
            self._vehicles.append(_Vehicle(vi, fdm, ap))
        self._by_id = {v.init.vehicle: v for v in self._vehicles}
        self._frames = 0

    def apply(self, setpoints: Sequence[Setpoint]) -> None:
        for sp in setpoints:
            veh = self._by_id.get(sp.vehicle)
            if veh is None or not veh.ap.active:
                continue
            ref = veh.ap.ref
            speed = min(max(sp.speed_mps, ref.v_min_mps), ref.v_max_mps)
            veh.ap.set_setpoint(math.radians(sp.heading_deg % 360.0), speed, sp.altitude_m)

    def advance(self, dt_s: float) -> np.ndarray:
        if not dt_s > 0:
            return np.empty((0, len(self._vehicles), 2))
        n = max(1, round(dt_s * RATE_HZ))  # any positive dt_s advances: whole frames, never none
        latlon = np.empty((n, len(self._vehicles), 2))
        for i, veh in enumerate(self._vehicles):
            lat, lon = veh.nodes[0].get_double_value, veh.nodes[1].get_double_value
            out = latlon[:, i]
            if veh.crashed:
                out[:] = (lat(), lon())
                continue
            run = veh.fdm.run
            if veh.ap.active:
                step = veh.ap.step
                for k in range(n):
                    step()
                    run()
                    out[k] = (lat(), lon())
                if veh.nodes[6].get_double_value() < FUEL_EMPTY_LBS:
                    self.fail(veh.init.vehicle)  # out of fuel: the vehicle is lost
            else:
                agl = veh.nodes[5]
                for k in range(n):
                    if not veh.crashed:
                        run()
                        veh.crashed = agl.get_double_value() < 30.0  # on the ground: stop
                    out[k] = (lat(), lon())
        self._frames += n
        return self.frame.to_xy_arrays(latlon[..., 0], latlon[..., 1])

    def truth(self) -> list[VehicleTruth]:
        t = self.time_s
        out = []
        for veh in self._vehicles:
            lat, lon, h, psi_gt, vt, _, fuel, vn, ve, vd, phi, theta, psi, p, q, r, thr = (
                nd.get_double_value() for nd in veh.nodes
            )
            x, y = self.frame.to_xy(lat, lon)
            out.append(
                VehicleTruth(
                    veh.init.vehicle, t, x, y, h, math.degrees(psi_gt) % 360.0, vt * FT,
                    vn * FT, ve * FT, vd * FT, phi, theta, psi, p, q, r,
                    min(max(thr, 0.0), 1.0), min(fuel / veh.fuel0_lbs, 1.0), veh.ap.active,
                )
            )  # fmt: skip
        return out

    def telemetry(self) -> list[Telemetry]:
        return [t.telemetry() for t in self.truth()]

    def fuel_left_lbs(self, vehicle: int) -> float:
        """Fuel left in ``vehicle`` (lbs, all tanks). A vehicle whose fuel runs out goes inactive
        by itself, like a fault."""
        return self._by_id[vehicle].nodes[6].get_double_value()

    def fail(self, vehicle: int) -> None:
        veh = self._by_id.get(vehicle)
        if veh is None or not veh.ap.active:
            return
        veh.ap.disengage()
        fdm = veh.fdm
        fdm["fcs/throttle-cmd-norm"] = 0.0
        fdm["propulsion/cutoff_cmd"] = 1.0
        fdm["fcs/fbw-override"] = 0.0  # neutral stick through the stock fly-by-wire

    @property
    def time_s(self) -> float:
        return self._frames / RATE_HZ

    @property
    def frame_s(self) -> float:
        return 1.0 / RATE_HZ

    # ------------------------------------------------------------------ extras
    def fdm(self, vehicle: int) -> jsbsim.FGFDMExec:
        """The FGFDMExec of ``vehicle`` (for measurements and tests)."""
        return self._by_id[vehicle].fdm

    def autopilot(self, vehicle: int) -> F16Autopilot:
        """The autopilot of ``vehicle``."""
        return self._by_id[vehicle].ap
