# Example 3 of the paper (Section VI-D): Example 2 plus five vehicles and five targets, m = 10
# and q = 15, two vehicles a target, types mixed, all active. (The paper's text says "adds ten
# vehicles", but m = 10 means five more.) The first five vehicles and ten targets are those of
# example2.yaml; the new ones are placed by hand around the east and north of the same area
# (about 40 km x 32 km), the paper giving no coordinates; the paper's total is 290.11 s.
name: example3
seed: 3
origin: {lat_deg: -33.95, lon_deg: 151.18, alt_m: 0}
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 45, speed_mps: 135}
  - {id: 2, type: type2, x_m: 3000, y_m: -1500, heading_deg: 30, speed_mps: 135}
  - {id: 3, type: type1, x_m: 6000, y_m: -2250, heading_deg: 10, speed_mps: 135}
  - {id: 4, type: type1, x_m: -1500, y_m: 3750, heading_deg: 70, speed_mps: 135}
  - {id: 5, type: type2, x_m: -2250, y_m: 7500, heading_deg: 90, speed_mps: 135}
  - {id: 6, type: type1, x_m: 23000, y_m: -2000, heading_deg: 330, speed_mps: 135}
  - {id: 7, type: type2, x_m: 26000, y_m: 3000, heading_deg: 300, speed_mps: 135}
  - {id: 8, type: type1, x_m: 24000, y_m: 22000, heading_deg: 225, speed_mps: 135}
  - {id: 9, type: type2, x_m: 14000, y_m: 26000, heading_deg: 180, speed_mps: 135}
  - {id: 10, type: type1, x_m: -3000, y_m: 22000, heading_deg: 120, speed_mps: 135}
targets:
  - {id: 1, x_m: 4500, y_m: 9000, required: 2}
  - {id: 2, x_m: 10500, y_m: 2250, required: 2}
  - {id: 3, x_m: 15000, y_m: 10500, required: 2}
  - {id: 4, x_m: 7500, y_m: 4500, required: 2}
  - {id: 5, x_m: 18750, y_m: 4500, required: 2}
  - {id: 6, x_m: 12000, y_m: 15000, required: 2}
  - {id: 7, x_m: 20250, y_m: 13500, required: 2}
  - {id: 8, x_m: 2250, y_m: 14250, required: 2}
  - {id: 9, x_m: 3750, y_m: 6000, required: 2}
  - {id: 10, x_m: 15750, y_m: 6750, required: 2}
  - {id: 11, x_m: 31000, y_m: -3000, required: 2}
  - {id: 12, x_m: 13000, y_m: 29000, required: 2}
  - {id: 13, x_m: 30000, y_m: 27000, required: 2}
  - {id: 14, x_m: -6000, y_m: 28000, required: 2}
  - {id: 15, x_m: 34000, y_m: 12000, required: 2}
planner: {formulation: default, loiter_radius_m: 1500, capture_radius_m: 50,
          simultaneity_tolerance_s: 1.0, replan_period_s: 1.0, max_time_s: 3600}
