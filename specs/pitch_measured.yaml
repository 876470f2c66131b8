# The pitch problem of specs/pitch.yaml with a measured plant family: three members identified
# from simulated closed-loop chirp flights (benchmarks/make_measured.py: `qft simulate`'s chirp
# experiment on the thesis quadrotor with the inertias scaled by 0.8, 1.0, 1.2, identified
# with `qft identify`'s estimator from the gyro rate; docs/identify.md gives the accuracy).
# The design frequencies are those of specs/pitch.yaml inside every member's measured band
# (2.5 .. 77 rad/s): 0.01, 0.06, 1 rad/s and 100 .. 400 rad/s are not measured and refused.
# The controller and prefilter are the hand-shaped design of specs/pitch_handshaped.yaml,
# which passes the parametric family (37 plants, +-25 % on Iyy and km).
# `qft check specs/pitch_measured.yaml` judges it on the measured members: at their measured
# frequencies only, stability by a Nyquist count on the data with no open-loop RHP poles stated.
qft: 1
name: quadrotor pitch attitude, identified members (simulated chirp flights)
plant:
  frd: [data/pitch_measured_nominal.csv, data/pitch_measured_light.csv, data/pitch_measured_heavy.csv]
  frd_unstable_poles: 0
frequencies: [5, 10, 20, 50]
specs:
  - {type: stability, weight: 1.2}
  - type: tracking
    lower: "(7.5*s + 750)/((s + 7.5)*(s^2 + 20*s + 100))"
    upper: "(100*s + 200)/((s + 2)*(s^2 + 20*s + 100))"
  - {type: input_disturbance, weight: 1.2}
controller: "2*(s/6 + 1)^2*(s + 1)/s"
prefilter: "(s/100 + 1)*(s/400 + 1)/((s/6 + 1)*(s/10 + 1))"
realization: {rolloff: double_pole, wf_rad_s: 300}
