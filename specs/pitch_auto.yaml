# Designed by `qft design --auto` (seed 1, dense); realized high-frequency gain 2338.48 (lim s^0 C(s)).
qft: 1
name: quadrotor pitch attitude, automatic design
plant:
  expression: 1/(Iyy*s^2*(km*s + 1))
  parameters:
    Iyy:
      nominal: 0.0123
      range:
      - -25%
      - +25%
      points: 6
    km:
      nominal: 0.1
      range:
      - -25%
      - +25%
      points: 6
frequencies:
- 0.01
- 0.06
- 1
- 5
- 10
- 20
- 50
- 100
- 200
- 400
specs:
- type: stability
  weight: 1.2
- type: tracking
  lower: (7.5*s + 750)/((s + 7.5)*(s^2 + 20*s + 100))
  upper: (100*s + 200)/((s + 2)*(s^2 + 20*s + 100))
- type: input_disturbance
  weight: 1.2
controller:
- gain: 0.09468389676615661
- integrator: 1
- real_zero: 2.609469623269028
- real_zero: 0.10948796157816394
- real_zero: 12.754575390919241
prefilter: (0.2410213695600116*s^2 + 19.32248642283807*s + 1.0)/(0.15223548443878693*s^3 + 5.152576222205268*s^2
  + 19.575519697456905*s + 1.0)
realization:
  rolloff: double_pole
  wf_rad_s: 300
