qft_export: 1
provenance:
  toolkit: qft 0.2.0
  spec: pitch_handshaped.yaml
  spec_sha256: 762bfec995ddcd7a9cc2d48b1cb47b82299bc6fbb366b20d48c486adb1554b25
  date_utc: '2025-12-12T00:00:00Z'
signals:
  controller_input: pitch error e = F(r) - y, rad
  controller_output: torque command, N m
  sign_convention: 'negative feedback: u = C e, e = F r - y; positive u raises y'
  prefilter: F acts on the reference r only
sample_rate_hz: 400.0
method: tustin
prewarp_rad_s: null
continuous:
  controller: 2*(s/6 + 1)^2*(s + 1)/s
  prefilter: (s/100 + 1)*(s/400 + 1)/((s/6 + 1)*(s/10 + 1))
  realization:
    rolloff: double_pole
    wf_rad_s: 300.0
    filter: 1/((s/300.0 + 1)^2)
  realized_controller: (2*(s/6 + 1)^2*(s + 1)/s)*(1/((s/300.0 + 1)^2))
discrete:
  controller:
    num_z:
    - 2687.801838842975
    - -7976.660599173554
    - 7890.711301653582
    - -2601.851053719697
    den_z:
    - 1.0
    - -1.9090909090909087
    - 1.1157024793388426
    - -0.20661157024793375
    sos:
    - - 2687.801838842975
      - -5295.569876024346
      - 2608.363822306261
      - 1.0
      - -0.9090909090909072
      - 0.2066115702479331
    - - 1.0
      - -0.9975031211018728
      - 0.0
      - 1.0
      - -1.0
      - 0.0
    sos_layout: b0 b1 b2 a0 a1 a2 per section (scipy; y = b.x - a1 y1 - a2 y2)
  prefilter:
    num_z:
    - 0.002481389578163795
    - -0.0027570995312928837
    - 0.0006433232239682063
    den_z:
    - 1.0
    - -1.960420304506326
    - 0.9607879177771651
    sos:
    - - 0.002481389578163795
      - -0.0027570995312928837
      - 0.0006433232239682063
      - 1.0
      - -1.960420304506326
      - 0.9607879177771651
    sos_layout: b0 b1 b2 a0 a1 a2 per section (scipy; y = b.x - a1 y1 - a2 y2)
verification:
  frequency_response:
    controller:
      up_to_rad_s: 400.0
      max_gain_error_pct: 6.202599521423013
      max_phase_error_deg: 4.648029752260155
      at_rad_s:
        gain: 400.0
        phase: 400.0
    prefilter:
      up_to_rad_s: 400.0
      max_gain_error_pct: 4.596255157404938
      max_phase_error_deg: 3.487919849493071
      at_rad_s:
        gain: 400.0
        phase: 400.0
  checks:
    continuous:
      passed: true
      controller: (2*(s/6 + 1)^2*(s + 1)/s)*(1/((s/300.0 + 1)^2))
      specs:
        stability:
          passed: true
          margin_db: 0.32482341589569086
          design_margin_db: 4.188393278206531
        tracking:
          passed: true
          margin_db: 3.2034408778151563e-09
          design_margin_db: 8.943077651105089
        input_disturbance:
          passed: true
          margin_db: 9.241848401979503
          design_margin_db: 9.426881936026238
      stability:
        passed: true
        unstable: 0
      design_frequencies_passed: true
    sampled_data:
      passed: true
      controller: discrete controller at 400 Hz (with zero-order hold)
      specs:
        stability:
          passed: true
          margin_db: 0.2971495725104899
          design_margin_db: 1.8540929683239464
        tracking:
          passed: true
          margin_db: 3.2016790515331137e-09
          design_margin_db: 8.884943900991486
        input_disturbance:
          passed: true
          margin_db: 9.241846346447527
          design_margin_db: 9.409519528828426
      stability:
        passed: true
        unstable: 0
      design_frequencies_passed: true
  firmware:
    ardupilot:
      check:
        passed: false
        controller: ardupilot firmware loop at 400 Hz (ATC_ANG_PIT_P=6, ATC_RAT_PIT_P=0.171102, ATC_RAT_PIT_I=0.146658,
          ATC_RAT_PIT_D=0.0244431, ATC_RAT_PIT_FF=0, ATC_RAT_PIT_IMAX=0.5, ATC_RAT_PIT_FLTT=47.7465, ATC_RAT_PIT_FLTE=0,
          ATC_RAT_PIT_FLTD=47.7465, ATC_RAT_PIT_SMAX=0, ATC_RATE_FF_ENAB=1, ATC_ACCEL_P_MAX=110000, ATC_INPUT_TC=0.15,
          INS_GYRO_FILTER=20, INS_GYRO_RATE=0, INS_HNTCH_ENABLE=0, SCHED_LOOP_RATE=400, MOT_BAT_VOLT_MAX=0,
          MOT_THST_EXPO=0.65)
        specs:
          stability:
            passed: false
            margin_db: -15.01363287726904
            design_margin_db: -6.443386319251424
          tracking:
            passed: false
            margin_db: -37.47906167721483
            design_margin_db: 8.98762519548185
          input_disturbance:
            passed: true
            margin_db: 9.313793253968376
            design_margin_db: 9.60423163790028
        stability:
          passed: true
          unstable: 0
        design_frequencies_passed: false
      parameters:
        ATC_ANG_RLL_P: 6.000000175545604
        ATC_RAT_RLL_P: 0.17110151041523325
        ATC_RAT_RLL_I: 0.14665843688579006
        ATC_RAT_RLL_D: 0.024443073529443908
        ATC_RAT_RLL_FF: 0.0
        ATC_RAT_RLL_IMAX: 0.5
        ATC_RAT_RLL_FLTT: 47.7464829275686
        ATC_RAT_RLL_FLTE: 0.0
        ATC_RAT_RLL_FLTD: 47.7464829275686
        ATC_RAT_RLL_SMAX: 0.0
        ATC_RATE_FF_ENAB: 1.0
        ATC_ACCEL_R_MAX: 110000.0
        ATC_INPUT_TC: 0.15
        INS_GYRO_FILTER: 20.0
        INS_GYRO_RATE: 0.0
        INS_HNTCH_ENABLE: 0.0
        SCHED_LOOP_RATE: 400.0
        MOT_BAT_VOLT_MAX: 0.0
        MOT_THST_EXPO: 0.65
        ATC_ANG_PIT_P: 6.000000175545604
        ATC_RAT_PIT_P: 0.17110151041523325
        ATC_RAT_PIT_I: 0.14665843688579006
        ATC_RAT_PIT_D: 0.024443073529443908
        ATC_RAT_PIT_FF: 0.0
        ATC_RAT_PIT_IMAX: 0.5
        ATC_RAT_PIT_FLTT: 47.7464829275686
        ATC_RAT_PIT_FLTE: 0.0
        ATC_RAT_PIT_FLTD: 47.7464829275686
        ATC_RAT_PIT_SMAX: 0.0
        ATC_ACCEL_P_MAX: 110000.0
    px4:
      check:
        passed: false
        controller: px4 firmware loop at 400 Hz (MC_PITCH_P=2.64556, MC_PITCHRATE_P=0.22469, MC_PITCHRATE_I=0.235194,
          MC_PITCHRATE_D=0.0172839, MC_PITCHRATE_FF=0, MC_PITCHRATE_K=1, MC_PR_INT_LIM=0.3, IMU_GYRO_CUTOFF=40,
          IMU_DGYRO_CUTOFF=47.7465, IMU_GYRO_RATEMAX=400, IMU_GYRO_NF0_FRQ=0, THR_MDL_FAC=0, imu_raw_rate_hz=1000)
        specs:
          stability:
            passed: false
            margin_db: -2.7106517131786747
            design_margin_db: -1.7636822633034135
          tracking:
            passed: false
            margin_db: -63.51130504489141
            design_margin_db: 9.096797415000532
          input_disturbance:
            passed: true
            margin_db: 9.270206764415168
            design_margin_db: 9.564904388974632
        stability:
          passed: true
          unstable: 0
        design_frequencies_passed: false
      parameters:
        MC_ROLL_P: 2.6455619111856357
        MC_ROLLRATE_P: 0.2246902195942454
        MC_ROLLRATE_I: 0.23519353941966484
        MC_ROLLRATE_D: 0.017283863045711185
        MC_ROLLRATE_FF: 0.0
        MC_ROLLRATE_K: 1.0
        MC_RR_INT_LIM: 0.3
        IMU_GYRO_CUTOFF: 40.0
        IMU_DGYRO_CUTOFF: 47.7464829275686
        IMU_GYRO_RATEMAX: 400.0
        IMU_GYRO_NF0_FRQ: 0.0
        THR_MDL_FAC: 0.0
        MC_PITCH_P: 2.6455619111856357
        MC_PITCHRATE_P: 0.2246902195942454
        MC_PITCHRATE_I: 0.23519353941966484
        MC_PITCHRATE_D: 0.017283863045711185
        MC_PITCHRATE_FF: 0.0
        MC_PITCHRATE_K: 1.0
        MC_PR_INT_LIM: 0.3
  regressions:
    sampled_data: []
    ardupilot:
    - stability (margin +0.32 -> -15.01 dB)
    - tracking (margin +0.00 -> -37.48 dB)
    px4:
    - stability (margin +0.32 -> -2.71 dB)
    - tracking (margin +0.00 -> -63.51 dB)
  float32:
    check:
      passed: true
      controller: discrete controller at 400 Hz (with zero-order hold)
      specs:
        stability:
          passed: true
          margin_db: 0.2972702654572312
          design_margin_db: 1.8540882003442123
        tracking:
          passed: true
          margin_db: 6.785724552627201e-09
          design_margin_db: 8.885538420680955
        input_disturbance:
          passed: true
          margin_db: 9.241026200898844
          design_margin_db: 9.409609993068736
      stability:
        passed: true
        unstable: 0
      design_frequencies_passed: true
    regressions: []
    prefilter_dc_gain:
      float64: 1.0
      float32: 1.0
    c_type: float
limits:
  torque_max_nm: 2.272854740981482
  note: full-scale torque of the vehicle block
