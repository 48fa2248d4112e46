# Model (1) identified for JSBSim's F-16 under our autopilot (python -m sitl_bridge.identify).
airframe: f16
jsbsim_version: 1.3.3
fuel_lbs_per_internal_tank: 1500.0
altitudes_m:
- 1000.0
- 1600.0
alpha_theta: 0.625
alpha_v: 0.035
v_min_mps: 121.0
v_max_mps: 148.0
turn_rate_max_dps: 12.97
reference_model:
  alpha_theta: 1.0
  alpha_v: 0.035
  turn_rate_max_dps: 13.0
  v_min_mps: 121.0
  v_max_mps: 148.0
turn_fraction: 0.8
sustained_turn_rate_min_dps: 12.99
fit_rms_heading_deg: 3.108
fit_rms_speed_mps: 0.07
max_altitude_error_m: 20.56
step_max_altitude_error_m: 20.56
best_turn_rate_dps:
  v121_h1000: 17.88
  v135_h1000: 19.5
  v148_h1000: 19.22
  v121_h1600: 16.21
  v135_h1600: 18.82
  v148_h1600: 18.33
best_turn_bank_deg:
  v121_h1000: 84.95
  v135_h1000: 82.12
  v148_h1000: 81.73
  v121_h1600: 84.95
  v135_h1600: 82.22
  v148_h1600: 81.44
sustained_turn_rate_dps:
  v121_h1000: 12.99
  v135_h1000: 12.99
  v148_h1000: 12.99
  v121_h1600: 12.99
  v135_h1600: 12.99
  v148_h1600: 12.99
sustained_turn_altitude_error_m:
  v121_h1000: 13.7
  v135_h1000: 13.33
  v148_h1000: 13.43
  v121_h1600: 14.58
  v135_h1600: 14.42
  v148_h1600: 13.77
sustained_fraction_of_best:
  v121_h1000: 0.727
  v135_h1000: 0.666
  v148_h1000: 0.676
  v121_h1600: 0.801
  v135_h1600: 0.69
  v148_h1600: 0.709
tracks:
- kind: heading
  altitude_m: 1000.0
  step: 10.0
  rms: 0.739
  max_altitude_error_m: 3.26
- kind: heading
  altitude_m: 1000.0
  step: -10.0
  rms: 0.829
  max_altitude_error_m: 5.23
- kind: heading
  altitude_m: 1000.0
  step: 30.0
  rms: 2.301
  max_altitude_error_m: 11.45
- kind: heading
  altitude_m: 1000.0
  step: -30.0
  rms: 3.317
  max_altitude_error_m: 17.61
- kind: heading
  altitude_m: 1000.0
  step: 90.0
  rms: 3.13
  max_altitude_error_m: 13.33
- kind: heading
  altitude_m: 1000.0
  step: -90.0
  rms: 4.575
  max_altitude_error_m: 20.56
- kind: heading
  altitude_m: 1000.0
  step: 179.0
  rms: 3.021
  max_altitude_error_m: 13.33
- kind: heading
  altitude_m: 1000.0
  step: -179.0
  rms: 4.24
  max_altitude_error_m: 20.56
- kind: heading
  altitude_m: 1600.0
  step: 10.0
  rms: 0.704
  max_altitude_error_m: 3.07
- kind: heading
  altitude_m: 1600.0
  step: -10.0
  rms: 0.73
  max_altitude_error_m: 3.55
- kind: heading
  altitude_m: 1600.0
  step: 30.0
  rms: 2.458
  max_altitude_error_m: 13.03
- kind: heading
  altitude_m: 1600.0
  step: -30.0
  rms: 2.997
  max_altitude_error_m: 16.05
- kind: heading
  altitude_m: 1600.0
  step: 90.0
  rms: 3.321
  max_altitude_error_m: 14.42
- kind: heading
  altitude_m: 1600.0
  step: -90.0
  rms: 4.046
  max_altitude_error_m: 17.79
- kind: heading
  altitude_m: 1600.0
  step: 179.0
  rms: 3.172
  max_altitude_error_m: 14.42
- kind: heading
  altitude_m: 1600.0
  step: -179.0
  rms: 3.771
  max_altitude_error_m: 17.79
- kind: speed
  altitude_m: 1000.0
  step: 13.0
  rms: 0.029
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
  rms: 0.128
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
