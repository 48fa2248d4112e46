# Model (1) identified for JSBSim's F-16 under our autopilot: sitl-bridge identify f16 --turn-fraction 0.92 --scheduled --out aircraft/f16-agile.yaml
airframe: f16
jsbsim_version: 1.3.3
fuel_lbs_per_internal_tank: 1500.0
altitudes_m:
- 1000.0
- 1600.0
alpha_theta: 0.7063
alpha_v: 0.035
v_min_mps: 121.0
v_max_mps: 148.0
turn_rate_max_dps: 15.52
fit_turn_rate_dps: 14.47
reference_model:
  alpha_theta: 1.0
  alpha_v: 0.035
  turn_rate_max_dps: 15.51
  v_min_mps: 121.0
  v_max_mps: 148.0
  schedule_speeds_mps:
  - 121.0
  - 135.0
  - 148.0
  schedule_altitudes_m:
  - 1000.0
  - 1600.0
  schedule_rates_dps:
  - - 16.89
    - 17.56
    - 17.37
  - - 15.51
    - 17.31
    - 16.64
turn_fraction: 0.92
turn_limit_scheduled: true
sustained_turn_rate_min_dps: 15.52
fit_rms_heading_deg: 4.592
planning_rms_heading_deg: 5.082
fit_rms_speed_mps: 0.07
max_altitude_error_m: 24.86
step_max_altitude_error_m: 24.86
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
  v121_h1000: 16.91
  v135_h1000: 17.55
  v148_h1000: 17.36
  v121_h1600: 15.52
  v135_h1600: 17.56
  v148_h1600: 16.67
sustained_turn_altitude_error_m:
  v121_h1000: 14.16
  v135_h1000: 17.05
  v148_h1000: 18.4
  v121_h1600: 12.57
  v135_h1600: 17.41
  v148_h1600: 17.2
sustained_fraction_of_best:
  v121_h1000: 0.921
  v135_h1000: 0.919
  v148_h1000: 0.919
  v121_h1600: 0.921
  v135_h1600: 0.933
  v148_h1600: 0.922
tracks:
- kind: heading
  altitude_m: 1000.0
  step: 10.0
  rms: 0.735
  max_altitude_error_m: 3.09
- kind: heading
  altitude_m: 1000.0
  step: -10.0
  rms: 0.833
  max_altitude_error_m: 4.52
- kind: heading
  altitude_m: 1000.0
  step: 30.0
  rms: 2.259
  max_altitude_error_m: 10.77
- kind: heading
  altitude_m: 1000.0
  step: -30.0
  rms: 2.799
  max_altitude_error_m: 14.78
- kind: heading
  altitude_m: 1000.0
  step: 90.0
  rms: 4.938
  max_altitude_error_m: 17.17
- kind: heading
  altitude_m: 1000.0
  step: -90.0
  rms: 5.447
  max_altitude_error_m: 24.86
- kind: heading
  altitude_m: 1000.0
  step: 179.0
  rms: 6.076
  max_altitude_error_m: 17.05
- kind: heading
  altitude_m: 1000.0
  step: -179.0
  rms: 7.245
  max_altitude_error_m: 24.74
- kind: heading
  altitude_m: 1600.0
  step: 10.0
  rms: 0.73
  max_altitude_error_m: 2.92
- kind: heading
  altitude_m: 1600.0
  step: -10.0
  rms: 0.763
  max_altitude_error_m: 3.15
- kind: heading
  altitude_m: 1600.0
  step: 30.0
  rms: 2.333
  max_altitude_error_m: 11.52
- kind: heading
  altitude_m: 1600.0
  step: -30.0
  rms: 2.589
  max_altitude_error_m: 13.7
- kind: heading
  altitude_m: 1600.0
  step: 90.0
  rms: 5.055
  max_altitude_error_m: 17.52
- kind: heading
  altitude_m: 1600.0
  step: -90.0
  rms: 5.074
  max_altitude_error_m: 21.62
- kind: heading
  altitude_m: 1600.0
  step: 179.0
  rms: 5.573
  max_altitude_error_m: 17.41
- kind: heading
  altitude_m: 1600.0
  step: -179.0
  rms: 6.381
  max_altitude_error_m: 21.51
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
