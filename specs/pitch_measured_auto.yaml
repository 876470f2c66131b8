# The controller and prefilter designed from the identified members alone
# (qft design specs/pitch_measured_search.yaml --auto --time-budget 40, seed 0): qft check on the
# measured members PASSES (at their measured frequencies; stability by the Nyquist count on the
# data).  Checked against the parametric family of specs/pitch.yaml (Iyy and km +-25 %, 37 plants,
# tests/test_frd_design.py) it FAILS the stability margin by 0.34 dB at 8.2 rad/s for the corner
# Iyy = 0.015375, km = 0.125 s: the chirp flights varied the inertia only, so the motor time
# constant's uncertainty is not in the data, and a design from data covers what the data covers.
qft: 1
name: quadrotor pitch attitude, designed from identified members (simulated chirp flights)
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
controller:
  - {gain: 0.6270045487149163}
  - {integrator: 1}
  - {real_zero: 1.4315428555823984}
  - {real_zero: 13.807938242714984}
  - {real_zero: 1.4026095099047866}
prefilter: "(0.011040482471768963*s^2 + 0.3373321847891176*s + 1.0)/(0.006415881671534403*s^3 + 0.1086669191458077*s^2 + 0.6085577377294844*s + 1.0)"
realization: {rolloff: double_pole, wf_rad_s: 300}
