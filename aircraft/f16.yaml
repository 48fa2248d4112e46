# Model (1) identified for JSBSim's F-16 under our autopilot (python -m sitl_bridge.identify).
airframe: f16
jsbsim_version: 1.3.3
fuel_lbs_per_internal_tank: 1500.0
altitudes_m:
- 1000.0
- 1600.0
alpha_theta: 0.7313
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
fit_rms_heading_deg: 2.506
fit_rms_speed_mps: 0.07
max_altitude_error_m: 16.98
step_max_altitude_error_m: 16.98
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
  v121_h1000: 10.96
  v135_h1000: 9.85
  v148_h1000: 8.54
  v121_h1600: 12.06
  v135_h1600: 10.72
  v148_h1600: 9.44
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
  rms: 0.798
  max_altitude_error_m: 3.06
- kind: heading
  altitude_m: 1000.0
  step: -10.0
  rms: 0.905
  max_altitude_error_m: 4.48
- kind: heading
  altitude_m: 1000.0
  step: 30.0
  rms: 2.328
  max_altitude_error_m: 9.9
- kind: heading
  altitude_m: 1000.0
  step: -30.0
  rms: 2.916
  max_altitude_error_m: 16.98
- kind: heading
  altitude_m: 1000.0
  step: 90.0
  rms: 2.745
  max_altitude_error_m: 9.85
- kind: heading
  altitude_m: 1000.0
  step: -90.0
  rms: 3.167
  max_altitude_error_m: 16.52
- kind: heading
  altitude_m: 1000.0
  step: 179.0
  rms: 2.674
  max_altitude_error_m: 9.85
- kind: heading
  altitude_m: 1000.0
  step: -179.0
  rms: 3.004
  max_altitude_error_m: 16.52
- kind: heading
  altitude_m: 1600.0
  step: 10.0
  rms: 0.775
  max_altitude_error_m: 2.89
- kind: heading
  altitude_m: 1600.0
  step: -10.0
  rms: 0.827
  max_altitude_error_m: 3.51
- kind: heading
  altitude_m: 1600.0
  step: 30.0
  rms: 2.387
  max_altitude_error_m: 10.08
- kind: heading
  altitude_m: 1600.0
  step: -30.0
  rms: 2.656
  max_altitude_error_m: 12.39
- kind: heading
  altitude_m: 1600.0
  step: 90.0
  rms: 2.776
  max_altitude_error_m: 10.72
- kind: heading
  altitude_m: 1600.0
  step: -90.0
  rms: 2.932
  max_altitude_error_m: 13.93
- kind: heading
  altitude_m: 1600.0
  step: 179.0
  rms: 2.699
  max_altitude_error_m: 10.72
- kind: heading
  altitude_m: 1600.0
  step: -179.0
  rms: 2.816
  max_altitude_error_m: 13.93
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
