# Model (1) identified for JSBSim's F-16 under our autopilot: sitl-bridge identify f16 --turn-fraction 0.92 --scheduled --fuel-lbs 500 --out aircraft/f16-agile-light.yaml
airframe: f16
jsbsim_version: 1.3.3
fuel_lbs_per_internal_tank: 500.0
altitudes_m:
- 1000.0
- 1600.0
alpha_theta: 0.675
alpha_v: 0.0349
v_min_mps: 121.0
v_max_mps: 148.0
turn_rate_max_dps: 18.18
fit_turn_rate_dps: 15.25
reference_model:
  alpha_theta: 1.0
  alpha_v: 0.035
  turn_rate_max_dps: 18.17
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
  - - 19.91
    - 20.3
    - 18.95
  - - 18.52
    - 19.4
    - 18.17
turn_fraction: 0.92
turn_limit_scheduled: true
sustained_turn_rate_min_dps: 18.18
fit_rms_heading_deg: 4.907
planning_rms_heading_deg: 7.409
fit_rms_speed_mps: 0.056
max_altitude_error_m: 27.49
step_max_altitude_error_m: 25.4
best_turn_rate_dps:
  v121_h1000: 21.64
  v135_h1000: 22.06
  v148_h1000: 20.6
  v121_h1600: 20.13
  v135_h1600: 21.09
  v148_h1600: 19.75
best_turn_bank_deg:
  v121_h1000: 83.75
  v135_h1000: 82.75
  v148_h1000: 82.0
  v121_h1600: 83.5
  v135_h1600: 83.0
  v148_h1600: 81.75
sustained_turn_rate_dps:
  v121_h1000: 19.89
  v135_h1000: 20.78
  v148_h1000: 18.98
  v121_h1600: 18.57
  v135_h1600: 19.64
  v148_h1600: 18.18
sustained_turn_altitude_error_m:
  v121_h1000: 15.65
  v135_h1000: 17.85
  v148_h1000: 27.49
  v121_h1600: 14.44
  v135_h1600: 18.69
  v148_h1600: 22.35
sustained_fraction_of_best:
  v121_h1000: 0.919
  v135_h1000: 0.942
  v148_h1000: 0.921
  v121_h1600: 0.923
  v135_h1600: 0.931
  v148_h1600: 0.921
tracks:
- kind: heading
  altitude_m: 1000.0
  step: 10.0
  rms: 0.694
  max_altitude_error_m: 3.02
- kind: heading
  altitude_m: 1000.0
  step: -10.0
  rms: 0.732
  max_altitude_error_m: 4.08
- kind: heading
  altitude_m: 1000.0
  step: 30.0
  rms: 2.147
  max_altitude_error_m: 11.51
- kind: heading
  altitude_m: 1000.0
  step: -30.0
  rms: 2.742
  max_altitude_error_m: 14.47
- kind: heading
  altitude_m: 1000.0
  step: 90.0
  rms: 4.882
  max_altitude_error_m: 18.04
- kind: heading
  altitude_m: 1000.0
  step: -90.0
  rms: 5.913
  max_altitude_error_m: 25.4
- kind: heading
  altitude_m: 1000.0
  step: 179.0
  rms: 7.024
  max_altitude_error_m: 17.85
- kind: heading
  altitude_m: 1000.0
  step: -179.0
  rms: 7.116
  max_altitude_error_m: 25.24
- kind: heading
  altitude_m: 1600.0
  step: 10.0
  rms: 0.675
  max_altitude_error_m: 2.84
- kind: heading
  altitude_m: 1600.0
  step: -10.0
  rms: 0.694
  max_altitude_error_m: 3.11
- kind: heading
  altitude_m: 1600.0
  step: 30.0
  rms: 2.222
  max_altitude_error_m: 12.09
- kind: heading
  altitude_m: 1600.0
  step: -30.0
  rms: 2.563
  max_altitude_error_m: 13.44
- kind: heading
  altitude_m: 1600.0
  step: 90.0
  rms: 5.478
  max_altitude_error_m: 18.89
- kind: heading
  altitude_m: 1600.0
  step: -90.0
  rms: 5.592
  max_altitude_error_m: 22.59
- kind: heading
  altitude_m: 1600.0
  step: 179.0
  rms: 6.55
  max_altitude_error_m: 18.69
- kind: heading
  altitude_m: 1600.0
  step: -179.0
  rms: 6.73
  max_altitude_error_m: 22.35
- kind: speed
  altitude_m: 1000.0
  step: 13.0
  rms: 0.022
  max_altitude_error_m: 0.08
- kind: speed
  altitude_m: 1000.0
  step: -27.0
  rms: 0.091
  max_altitude_error_m: 0.13
- kind: speed
  altitude_m: 1000.0
  step: 14.0
  rms: 0.03
  max_altitude_error_m: 0.1
- kind: speed
  altitude_m: 1000.0
  step: -14.0
  rms: 0.046
  max_altitude_error_m: 0.1
- kind: speed
  altitude_m: 1000.0
  step: 27.0
  rms: 0.045
  max_altitude_error_m: 0.16
- kind: speed
  altitude_m: 1600.0
  step: 13.0
  rms: 0.024
  max_altitude_error_m: 0.09
- kind: speed
  altitude_m: 1600.0
  step: -27.0
  rms: 0.101
  max_altitude_error_m: 0.14
- kind: speed
  altitude_m: 1600.0
  step: 14.0
  rms: 0.033
  max_altitude_error_m: 0.11
- kind: speed
  altitude_m: 1600.0
  step: -14.0
  rms: 0.051
  max_altitude_error_m: 0.11
- kind: speed
  altitude_m: 1600.0
  step: 27.0
  rms: 0.051
  max_altitude_error_m: 0.17
