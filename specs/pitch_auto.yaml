# The thesis pitch problem (plant, ranges, frequencies and specs of specs/pitch.yaml)
# designed automatically from the structure in specs/pitch_search.yaml:
#   qft design specs/pitch_search.yaml --auto --seed 1 --out out/auto
# C(s): PIDD^2 (gain, integrator, three real zeros searched in [0.1, 100] rad/s)
# realized with a double pole at 300 rad/s; F(s) from the LP prefilter synthesis.
# This is the CI gate's passing spec (tests/test_shaping.py, tests/test_cli.py).
# Designed by `qft design --auto` (seed 1, dense); realized high-frequency gain 2527.49 (lim s^0 C(s)).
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
- gain: 0.08548997428562037
- integrator: 1
- real_zero: 2.7926413763707973
- real_zero: 0.10000014475822155
- real_zero: 10.900630996319444
prefilter: (0.22984634556823066*s^2 + 20.744587094556827*s + 1.0)/(0.15950454686625046*s^3 + 5.536356061063645*s^2
  + 20.99928524021553*s + 1.0)
realization:
  rolloff: double_pole
  wf_rad_s: 300
