# Model (1) identified for JSBSim's F-16 under our autopilot (python -m sitl_bridge.identify).
airframe: f16
jsbsim_version: 1.3.3
fuel_lbs_per_internal_tank: 1500.0
altitudes_m:
- 1000.0
- 1600.0
alpha_theta: 1.0406
alpha_v: 0.0796
v_min_mps: 121.0
v_max_mps: 148.0
turn_rate_max_dps: 14.28
sustained_turn_rate_min_dps: 15.03
fit_rms_heading_deg: 6.689
fit_rms_speed_mps: 1.788
max_altitude_error_m: 5.48
step_max_altitude_error_m: 4.13
best_turn_rate_dps:
  v121_h1000: 18.3
  v135_h1000: 19.68
  v148_h1000: 19.67
  v121_h2500: 14.75
  v135_h2500: 17.15
  v148_h2500: 17.15
best_turn_bank_deg:
  v121_h1000: 84.95
  v135_h1000: 82.46
  v148_h1000: 82.36
  v121_h2500: 84.95
  v135_h2500: 81.48
  v148_h2500: 81.44
sustained_turn_rate_dps:
  v121_h1000: 18.38
  v135_h1000: 19.03
  v148_h1000: 19.9
  v121_h2500: 15.03
  v135_h2500: 17.3
  v148_h2500: 16.74
sustained_turn_altitude_error_m:
  v121_h1000: 2.43
  v135_h1000: 2.1
  v148_h1000: 5.48
  v121_h2500: 2.7
  v135_h2500: 2.14
  v148_h2500: 1.9
sustained_fraction_of_best:
  v121_h1000: 1.004
  v135_h1000: 0.967
  v148_h1000: 1.012
  v121_h2500: 1.019
  v135_h2500: 1.009
  v148_h2500: 0.976
autopilot_commanded_rate_dps: 30.0
tracks:
- kind: heading
  altitude_m: 1000.0
  step: 10.0
  rms: 1.3895758421282407
  max_altitude_error_m: 0.8925320395558174
- kind: heading
  altitude_m: 1000.0
  step: -10.0
  rms: 1.4172376998286513
  max_altitude_error_m: 1.037695038071206
- kind: heading
  altitude_m: 1000.0
  step: 30.0
  rms: 4.915724782937172
  max_altitude_error_m: 1.9646519126474686
- kind: heading
  altitude_m: 1000.0
  step: -30.0
  rms: 4.591493201361934
  max_altitude_error_m: 1.960452701529789
- kind: heading
  altitude_m: 1000.0
  step: 90.0
  rms: 8.499108461399173
  max_altitude_error_m: 2.0971610846102067
- kind: heading
  altitude_m: 1000.0
  step: -90.0
  rms: 6.524877280148004
  max_altitude_error_m: 2.839657208335325
- kind: heading
  altitude_m: 1000.0
  step: 179.0
  rms: 8.539490370541833
  max_altitude_error_m: 2.4707938929439024
- kind: heading
  altitude_m: 1000.0
  step: -179.0
  rms: 10.35697361304577
  max_altitude_error_m: 4.131294471302567
- kind: heading
  altitude_m: 1600.0
  step: 10.0
  rms: 1.387372085028288
  max_altitude_error_m: 0.7842317568063208
- kind: heading
  altitude_m: 1600.0
  step: -10.0
  rms: 1.4175087722320194
  max_altitude_error_m: 0.8615714401482819
- kind: heading
  altitude_m: 1600.0
  step: 30.0
  rms: 4.785151519389297
  max_altitude_error_m: 1.8724389587193855
- kind: heading
  altitude_m: 1600.0
  step: -30.0
  rms: 4.641702977993928
  max_altitude_error_m: 1.846972530785024
- kind: heading
  altitude_m: 1600.0
  step: 90.0
  rms: 8.193276443203812
  max_altitude_error_m: 1.9981154388665345
- kind: heading
  altitude_m: 1600.0
  step: -90.0
  rms: 6.900254353192281
  max_altitude_error_m: 2.073569332745592
- kind: heading
  altitude_m: 1600.0
  step: 179.0
  rms: 7.953468178616454
  max_altitude_error_m: 2.372553507813791
- kind: heading
  altitude_m: 1600.0
  step: -179.0
  rms: 8.164395114819902
  max_altitude_error_m: 2.9247828136176395
- kind: speed
  altitude_m: 1000.0
  step: 13.000820248937686
  rms: 0.7645841740131051
  max_altitude_error_m: 0.10179055071773746
- kind: speed
  altitude_m: 1000.0
  step: -26.999348018478884
  rms: 3.2731137601444864
  max_altitude_error_m: 1.5211609845637213
- kind: speed
  altitude_m: 1000.0
  step: 14.00100218189013
  rms: 0.8307108293356892
  max_altitude_error_m: 0.12260650397240624
- kind: speed
  altitude_m: 1000.0
  step: -13.999179751062314
  rms: 0.9254418343287671
  max_altitude_error_m: 0.11413494280577652
- kind: speed
  altitude_m: 1000.0
  step: 27.00100218189013
  rms: 1.6028260495378226
  max_altitude_error_m: 0.1899865174890465
- kind: speed
  altitude_m: 1600.0
  step: 13.000942655087414
  rms: 0.767020535966647
  max_altitude_error_m: 0.1113430125863033
- kind: speed
  altitude_m: 1600.0
  step: -26.999234493351565
  rms: 3.433894772031171
  max_altitude_error_m: 1.464312819909992
- kind: speed
  altitude_m: 1600.0
  step: 14.00154245843322
  rms: 0.8346123498725873
  max_altitude_error_m: 0.13493058876997566
- kind: speed
  altitude_m: 1600.0
  step: -13.999057344912586
  rms: 0.9399923892323384
  max_altitude_error_m: 0.12299231061047067
- kind: speed
  altitude_m: 1600.0
  step: 27.00154245843322
  rms: 1.6097028127919442
  max_altitude_error_m: 0.20741809735295647
