# Model (1) identified for JSBSim's F-16 under our autopilot (python -m sitl_bridge.identify).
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
turn_rate_max_dps: 13.72
reference_model:
  alpha_theta: 1.0
  alpha_v: 0.035
  turn_rate_max_dps: 13.8
  v_min_mps: 121.0
  v_max_mps: 148.0
turn_fraction: 0.85
sustained_turn_rate_min_dps: 13.78
fit_rms_heading_deg: 2.399
fit_rms_speed_mps: 0.07
max_altitude_error_m: 19.77
step_max_altitude_error_m: 19.77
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
  v121_h1000: 13.78
  v135_h1000: 13.78
  v148_h1000: 13.78
  v121_h1600: 13.78
  v135_h1600: 13.78
  v148_h1600: 13.78
sustained_turn_altitude_error_m:
  v121_h1000: 11.29
  v135_h1000: 12.57
  v148_h1000: 14.38
  v121_h1600: 10.23
  v135_h1600: 12.79
  v148_h1600: 12.75
sustained_fraction_of_best:
  v121_h1000: 0.771
  v135_h1000: 0.707
  v148_h1000: 0.717
  v121_h1600: 0.85
  v135_h1600: 0.732
  v148_h1600: 0.752
tracks:
- kind: heading
  altitude_m: 1000.0
  step: 10.0
  rms: 0.742
  max_altitude_error_m: 3.15
- kind: heading
  altitude_m: 1000.0
  step: -10.0
  rms: 0.785
  max_altitude_error_m: 4.12
- kind: heading
  altitude_m: 1000.0
  step: 30.0
  rms: 2.153
  max_altitude_error_m: 8.86
- kind: heading
  altitude_m: 1000.0
  step: -30.0
  rms: 2.494
  max_altitude_error_m: 15.8
- kind: heading
  altitude_m: 1000.0
  step: 90.0
  rms: 2.633
  max_altitude_error_m: 12.65
- kind: heading
  altitude_m: 1000.0
  step: -90.0
  rms: 3.012
  max_altitude_error_m: 19.77
- kind: heading
  altitude_m: 1000.0
  step: 179.0
  rms: 2.667
  max_altitude_error_m: 12.57
- kind: heading
  altitude_m: 1000.0
  step: -179.0
  rms: 2.957
  max_altitude_error_m: 19.77
- kind: heading
  altitude_m: 1600.0
  step: 10.0
  rms: 0.721
  max_altitude_error_m: 2.93
- kind: heading
  altitude_m: 1600.0
  step: -10.0
  rms: 0.742
  max_altitude_error_m: 3.1
- kind: heading
  altitude_m: 1600.0
  step: 30.0
  rms: 2.232
  max_altitude_error_m: 9.87
- kind: heading
  altitude_m: 1600.0
  step: -30.0
  rms: 2.422
  max_altitude_error_m: 13.24
- kind: heading
  altitude_m: 1600.0
  step: 90.0
  rms: 2.649
  max_altitude_error_m: 12.82
- kind: heading
  altitude_m: 1600.0
  step: -90.0
  rms: 2.799
  max_altitude_error_m: 16.61
- kind: heading
  altitude_m: 1600.0
  step: 179.0
  rms: 2.688
  max_altitude_error_m: 12.79
- kind: heading
  altitude_m: 1600.0
  step: -179.0
  rms: 2.813
  max_altitude_error_m: 16.61
- kind: speed
  altitude_m: 1000.0
  step: 13.0
  rms: 0.029
  max_altitude_error_m: 0.07
- kind: speed
  altitude_m: 1000.0
  step: -27.0
  rms: 0.116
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
  rms: 0.06
  max_altitude_error_m: 0.13
