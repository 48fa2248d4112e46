# Example 2 of the paper (Section VI-C): the set-up of Example 1 with two vehicle types
# cooperating, and all vehicles active (no faults). The paper lists "Type 1: Vehicles 1, 3 and 4,
# Type 2: Vehicles 2 and 3" (vehicle 3 twice, vehicle 5 missing); here vehicles 2 and 5 are
# Type 2. Positions as in example1.yaml (placed by hand; the paper gives none).
name: example2
seed: 2
origin: {lat_deg: -33.95, lon_deg: 151.18, alt_m: 0}
vehicles:
  - {id: 1, type: type1, x_m: 0, y_m: 0, heading_deg: 45, speed_mps: 135}
  - {id: 2, type: type2, x_m: 3000, y_m: -1500, heading_deg: 30, speed_mps: 135}
  - {id: 3, type: type1, x_m: 6000, y_m: -2250, heading_deg: 10, speed_mps: 135}
  - {id: 4, type: type1, x_m: -1500, y_m: 3750, heading_deg: 70, speed_mps: 135}
  - {id: 5, type: type2, x_m: -2250, y_m: 7500, heading_deg: 90, speed_mps: 135}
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
planner: {formulation: default, loiter_radius_m: 1500, capture_radius_m: 50,
          simultaneity_tolerance_s: 1.0, replan_period_s: 1.0, max_time_s: 3600}
