"""Small scenarios the tests share (YAML text)."""

PAIR = """name: pair
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 90, speed_mps: 135}
  - {id: 2, type: type1, x_m: 0, y_m: 2000, heading_deg: 90, speed_mps: 135}
targets:
  - {id: 1, x_m: 6000, y_m: 1500, required: 2}
"""

TINY = """\
name: tiny
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 90, speed_mps: 135}
targets:
  - {id: 1, x_m: 3000, y_m: 0}
"""

# two vehicles, two targets (one needs both): the command line's and the figures' scenario
SMALL = """name: small
seed: 4
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 90, speed_mps: 135}
  - {id: 2, type: type1, x_m: 0, y_m: 3000, heading_deg: 90, speed_mps: 135}
targets:
  - {id: 1, x_m: 9000, y_m: 2000, required: 2}
  - {id: 2, x_m: -4000, y_m: 6000, required: 1}
"""
