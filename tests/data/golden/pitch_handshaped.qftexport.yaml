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
        passed: true
        controller: ardupilot cascade at 400 Hz (Ka=6, Kp=0.171102, Ki=0.146658, Kd=0.0244431, D filter
          47.7465 Hz)
        specs:
          stability:
            passed: true
            margin_db: 0.36386093373977274
            design_margin_db: 4.312882266389676
          tracking:
            passed: true
            margin_db: 3.2047755070293585e-09
            design_margin_db: 9.082715048380406
          input_disturbance:
            passed: true
            margin_db: 9.258259543407636
            design_margin_db: 9.499211040694153
        stability:
          passed: true
          unstable: 0
        design_frequencies_passed: true
      parameters:
        ATC_ANG_PIT_P: 6.000000175545604
        ATC_RAT_PIT_P: 0.17110151041523325
        ATC_RAT_PIT_I: 0.14665843688579006
        ATC_RAT_PIT_D: 0.024443073529443908
        ATC_RAT_PIT_FLTD: 47.7464829275686
        ATC_RAT_PIT_FLTT: 47.7464829275686
        ATC_RAT_PIT_FF: 0.0
        ATC_RAT_PIT_IMAX: 0.5
    px4:
      check:
        passed: true
        controller: px4 cascade at 400 Hz (Ka=2.64556, Kp=0.31776, Ki=0.332614, Kd=0.0244431, D filter
          47.7465 Hz)
        specs:
          stability:
            passed: true
            margin_db: 0.44104182294685734
            design_margin_db: 4.506200325240487
          tracking:
            passed: true
            margin_db: 3.205111092987843e-09
            design_margin_db: 9.314069102748054
          input_disturbance:
            passed: true
            margin_db: 9.234317651051635
            design_margin_db: 9.57810001356253
        stability:
          passed: true
          unstable: 0
        design_frequencies_passed: true
      parameters:
        MC_PITCH_P: 2.6455619111856357
        MC_PITCHRATE_P: 0.3177599558827708
        MC_PITCHRATE_I: 0.33261389322982116
        MC_PITCHRATE_D: 0.024443073529443908
        MC_PITCHRATE_K: 1.0
        MC_PITCHRATE_FF: 0.0
  regressions:
    sampled_data: []
    ardupilot: []
    px4: []
limits:
  torque_max_nm: 2.272854740981482
  note: full-scale torque of the vehicle block
