# Model (1) identified for JSBSim's F-16 under our autopilot: sitl-bridge identify f16 --out aircraft/f16.yaml
airframe: f16
jsbsim_version: 1.3.3
fuel_lbs_per_internal_tank: 1500.0
altitudes_m:
- 1000.0
- 1600.0
alpha_theta: 0.6563
alpha_v: 0.035
v_min_mps: 121.0
v_max_mps: 148.0
turn_rate_max_dps: 11.8
fit_turn_rate_dps: 11.72
reference_model:
  alpha_theta: 1.0
  alpha_v: 0.035
  turn_rate_max_dps: 11.8
  v_min_mps: 121.0
  v_max_mps: 148.0
  schedule_speeds_mps: []
  schedule_altitudes_m: []
  schedule_rates_dps: []
turn_fraction: 0.7
turn_limit_scheduled: false
sustained_turn_rate_min_dps: 11.8
fit_rms_heading_deg: 1.877
planning_rms_heading_deg: 1.877
fit_rms_speed_mps: 0.07
max_altitude_error_m: 20.75
step_max_altitude_error_m: 20.75
best_turn_rate_dps:
  v121_h1000: 18.36
  v135_h1000: 19.09
  v148_h1000: 18.88
  v121_h1600: 16.86
  v135_h1600: 18.82
  v148_h1600: 18.09
best_turn_bank_deg:
  v121_h1000: 82.5
  v135_h1000: 82.0
  v148_h1000: 81.5
  v121_h1600: 81.25
  v135_h1600: 82.25
  v148_h1600: 81.25
sustained_turn_rate_dps:
  v121_h1000: 11.8
  v135_h1000: 11.8
  v148_h1000: 11.8
  v121_h1600: 11.8
  v135_h1600: 11.8
  v148_h1600: 11.8
sustained_turn_altitude_error_m:
  v121_h1000: 11.24
  v135_h1000: 12.61
  v148_h1000: 14.95
  v121_h1600: 10.86
  v135_h1600: 13.91
  v148_h1600: 14.76
sustained_fraction_of_best:
  v121_h1000: 0.643
  v135_h1000: 0.618
  v148_h1000: 0.625
  v121_h1600: 0.7
  v135_h1600: 0.627
  v148_h1600: 0.652
tracks:
- kind: heading
  altitude_m: 1000.0
  step: 10.0
  rms: 0.72
  max_altitude_error_m: 3.09
- kind: heading
  altitude_m: 1000.0
  step: -10.0
  rms: 0.782
  max_altitude_error_m: 4.52
- kind: heading
  altitude_m: 1000.0
  step: 30.0
  rms: 1.895
  max_altitude_error_m: 7.98
- kind: heading
  altitude_m: 1000.0
  step: -30.0
  rms: 2.303
  max_altitude_error_m: 14.08
- kind: heading
  altitude_m: 1000.0
  step: 90.0
  rms: 1.807
  max_altitude_error_m: 12.61
- kind: heading
  altitude_m: 1000.0
  step: -90.0
  rms: 2.344
  max_altitude_error_m: 20.75
- kind: heading
  altitude_m: 1000.0
  step: 179.0
  rms: 1.778
  max_altitude_error_m: 12.61
- kind: heading
  altitude_m: 1000.0
  step: -179.0
  rms: 2.315
  max_altitude_error_m: 20.75
- kind: heading
  altitude_m: 1600.0
  step: 10.0
  rms: 0.705
  max_altitude_error_m: 2.92
- kind: heading
  altitude_m: 1600.0
  step: -10.0
  rms: 0.722
  max_altitude_error_m: 3.15
- kind: heading
  altitude_m: 1600.0
  step: 30.0
  rms: 2.01
  max_altitude_error_m: 8.65
- kind: heading
  altitude_m: 1600.0
  step: -30.0
  rms: 2.218
  max_altitude_error_m: 11.54
- kind: heading
  altitude_m: 1600.0
  step: 90.0
  rms: 1.895
  max_altitude_error_m: 13.91
- kind: heading
  altitude_m: 1600.0
  step: -90.0
  rms: 2.204
  max_altitude_error_m: 17.68
- kind: heading
  altitude_m: 1600.0
  step: 179.0
  rms: 1.86
  max_altitude_error_m: 13.91
- kind: heading
  altitude_m: 1600.0
  step: -179.0
  rms: 2.175
  max_altitude_error_m: 17.68
- kind: speed
  altitude_m: 1000.0
  step: 13.0
  rms: 0.028
  max_altitude_error_m: 0.07
- kind: speed
  altitude_m: 1000.0
  step: -27.0
  rms: 0.117
  max_altitude_error_m: 0.13
- kind: speed
  altitude_m: 1000.0
  step: 14.0
  rms: 0.037
  max_altitude_error_m: 0.08
- kind: speed
  altitude_m: 1000.0
  step: -14.0
  rms: 0.057
  max_altitude_error_m: 0.1
- kind: speed
  altitude_m: 1000.0
  step: 27.0
  rms: 0.058
  max_altitude_error_m: 0.12
- kind: speed
  altitude_m: 1600.0
  step: 13.0
  rms: 0.031
  max_altitude_error_m: 0.07
- kind: speed
  altitude_m: 1600.0
  step: -27.0
  rms: 0.129
  max_altitude_error_m: 0.14
- kind: speed
  altitude_m: 1600.0
  step: 14.0
  rms: 0.036
  max_altitude_error_m: 0.09
- kind: speed
  altitude_m: 1600.0
  step: -14.0
  rms: 0.063
  max_altitude_error_m: 0.11
- kind: speed
  altitude_m: 1600.0
  step: 27.0
  rms: 0.059
  max_altitude_error_m: 0.13
