# The thesis pitch problem (specs/pitch.yaml: plant, ranges, frequencies and
# specs unchanged) with a controller and prefilter loop-shaped by hand with
# `qft design`.  It meets every bound at the design frequencies, every
# closed loop on the dense grid, and closed-loop stability of all 37 plants:
# it is the passing spec of the CI gate (tests/test_cli.py).
#
# C(s) = 2 (s/6 + 1)^2 (s + 1) / s: PID-like with a double zero at 6 rad/s;
#        high-frequency gain 2/36 = 0.0556 (eq. 20: 0.052).  Improper, like
#        eq. 20: a roll-off belongs to the realization (export issue).
# F(s) = 0.6 (s + 100) / ((s + 6)(s + 10)): F(0) = 1, relative degree 1 so that
#        |F T| falls like TL and TU above the bandwidth.
qft: 1
name: quadrotor pitch attitude, hand-shaped design
plant:
  expression: "1/(Iyy*s^2*(km*s + 1))"
  parameters:
    Iyy: {nominal: 12.3e-3, range: ["-25%", "+25%"], points: 6}
    km:  {nominal: 0.1,     range: ["-25%", "+25%"], points: 6}
frequencies: [0.01, 0.06, 1, 5, 10, 20, 50, 100, 200, 400]
specs:
  - {type: stability, weight: 1.2}
  - type: tracking
    lower: "(7.5*s + 750)/((s + 7.5)*(s^2 + 20*s + 100))"
    upper: "(100*s + 200)/((s + 2)*(s^2 + 20*s + 100))"
  - {type: input_disturbance, weight: 1.2}
controller: "2*(s/6 + 1)^2*(s + 1)/s"
prefilter: "0.6*(s + 100)/((s + 6)*(s + 10))"
