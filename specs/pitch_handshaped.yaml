# The thesis pitch problem (specs/pitch.yaml: plant, ranges, frequencies and
# specs unchanged) with a controller and prefilter loop-shaped by hand with
# `qft design`.  It meets every bound at the design frequencies, every
# closed loop on the dense grid, and closed-loop stability of all 37 plants:
# it is the passing spec of the CI gate (tests/test_cli.py).
#
# C(s) = 2 (s/6 + 1)^2 (s + 1) / s: PIDD^2 with a double zero at 6 rad/s;
#        high-frequency gain 2/36 = 0.0556 (eq. 20: 0.052).  Improper, like
#        eq. 20, so the realization adds a double real pole at 300 rad/s and
#        every check is made on C(s)/(s/300 + 1)^2.
# F(s) = (s/100 + 1)(s/400 + 1)/((s/6 + 1)(s/10 + 1)): F(0) = 1, biproper so that
#        |F T| does not fall below TL inside the design band.
# The vehicle block is Table 2's quadrotor (X frame, l = 0.26 m,
# kT = 1.5e-6 N s^2, kQ = 2.5e-8 N m s^2).  Its largest motor speed is not in
# the thesis: 2030 rad/s is assumed (twice the hover thrust, hover at
# 1435 rad/s for m = 1.26 kg).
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
prefilter: "(s/100 + 1)*(s/400 + 1)/((s/6 + 1)*(s/10 + 1))"
realization: {rolloff: double_pole, wf_rad_s: 300}
vehicle:
  axis: pitch
  frame: x
  arm_length_m: 0.26
  kT: 1.5e-6
  kQ: 2.5e-8
  max_motor_speed_rad_s: 2030
  imax: 0.5
