# The thesis pitch problem (plant, ranges, frequencies and specs of specs/pitch.yaml)
# designed automatically from the structure in specs/pitch_search.yaml:
#   qft design specs/pitch_search.yaml --auto --seed 1 --out out/auto
# C(s): PIDD^2 (gain, integrator, three real zeros searched in [0.1, 100] rad/s)
# realized with a double pole at 300 rad/s; F(s) from the LP prefilter synthesis.
# This is the CI gate's passing spec (tests/test_shaping.py, tests/test_cli.py).
# Designed by `qft design --auto` (seed 1, dense); realized high-frequency gain 2335.62 (lim s^0 C(s)).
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
- gain: 0.0871143625221858
- integrator: 1
- real_zero: 0.1
- real_zero: 11.760568125655364
- real_zero: 2.854317676755778
prefilter: (0.30639450226012155*s^2 + 19.061631103614985*s + 1.0)/(0.17475808622168773*s^3 + 5.1859939819376555*s^2
  + 19.316457069803825*s + 1.0)
realization:
  rolloff: double_pole
  wf_rad_s: 300
