# The thesis pitch problem designed for its processor: 400 Hz, zero-order hold, one sample of
# computation delay, Tustin (the implementation block; qft/implementation.py).  Made by
#   qft design specs/pitch_sampled_search.yaml --auto --seed 1 --time-budget 60 --out out/sampled
# and then `qft export specs/pitch_sampled.yaml` passes its sampled-data check by construction:
# the design's own check is already the exact discrete loop.  Its realized high-frequency gain is
# 2659 (lim s^0 C(s)), 5 % above the continuous design of specs/pitch_auto.yaml (2527): what the
# hold and the computation delay cost.  One zero ended on its search range's lower limit (0.1 rad/s).
qft: 1
name: quadrotor pitch attitude, sampled-data automatic design at 400 Hz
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
- gain: 0.08562553587107163
- integrator: 1
- real_zero: 10.067159037861703
- real_zero: 2.8784156337972786
- real_zero: 0.1000005472103948
prefilter: (0.2540403703335149*s^2 + 20.9935944159719*s + 1.0)/(0.20531535954231686*s^3 + 5.76540532176984*s^2
  + 21.2549438929858*s + 1.0)
realization:
  rolloff: double_pole
  wf_rad_s: 300
implementation:
  rate_hz: 400
  delay_samples: 1
