"""The bounds of a scenario file's values, and its defaults: one place, read by the validation,
the schema, the command line and the backends."""

from __future__ import annotations

MAX_SYSTEM_ID = 250  # vehicle ids are MAVLink system ids
FORMULATIONS = ("default", "paper")
DEFAULT_ALTITUDE_M = 1000.0
ALTITUDE_STEP_M = 150.0

MAX_ALPHA = 20.0  # 1/s
MAX_LEAD_DEG = 90.0
MAX_N_P = 20  # the paper formulation's problem grows as n_p * p
MAX_P = 50
MAX_NAME_CHARS = 100  # names output files (runs/<name>_seed<N>_<backend>.json within 255 bytes)
MAX_SEED = 2**32 - 1
MAX_DISTANCE_M = 500_000.0  # from the origin: the flat-earth frame's scale
MIN_ALTITUDE_M = 10.0
MAX_ALTITUDE_M = 20_000.0  # above what fixed-wing aircraft fly (an F-16's ceiling is 15 km)
MAX_ORIGIN_ALT_M = 9_000.0
MIN_SPEED_MPS = 1.0
# The encoding envelope (decided once, for every link): GLOBAL_POSITION_INT carries velocity
# as int16 cm/s (at most 327.67 m/s), GPS_RAW_INT's ground speed as uint16 cm/s; a type may
# fly at most MAX_SPEED_MPS, which leaves room for overshoot (the encoder saturates beyond).
MAX_SPEED_MPS = 300.0
# The scenario's area: a disc around the origin through its farthest vehicle or target, and
# AREA_MARGIN_M more for what flights do beyond (turns, loiter circles, overshoot). It must keep
# within MAX_AREA_LAT_DEG of the equator: nearer the poles the flat-earth frame's longitudes
# stretch without bound (at 90 degrees they divide by zero) and MAVLink's lat/lon overflow.
AREA_MARGIN_M = 200_000.0
MAX_AREA_LAT_DEG = 85.0
MIN_MERIDIAN_RADIUS_M = 6_335_439.0  # WGS-84's, at the equator
MAX_TURN_RATE_DPS = 180.0
FRAME_S = 1.0 / 120.0  # one simulation frame (JSBSim steps at 120 Hz)
MAX_TIME_S = 86_400.0  # one day of simulated time
MAX_RADIUS_M = 100_000.0
DEFAULT_ALTITUDE_NOTE = (
    f" (the default: {DEFAULT_ALTITUDE_M:g} m plus {ALTITUDE_STEP_M:g} m per vehicle listed "
    "before it; give altitude_m)"
)


def default_altitude_m(index: int) -> float:
    """The altitude of the vehicle listed at ``index`` when the file gives none."""
    return DEFAULT_ALTITUDE_M + ALTITUDE_STEP_M * index
