# Automatic design from measured data: the three identified members of specs/pitch_measured.yaml
# (inertia x0.8, x1.0, x1.2 from simulated chirp flights) and the PIDD^2 structure of
# specs/pitch_search.yaml (zeros searched in [0.3, 30] rad/s, inside the measured band).
# The search judges the measured members at their measured frequencies only and their
# stability by a Nyquist count on the data (plant.frd_unstable_poles: 0).  Its result is
# specs/pitch_measured_auto.yaml:  qft design specs/pitch_measured_search.yaml --auto --time-budget 40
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
  - gain: auto
  - integrator: 1
  - real_zero: {free: [0.3, 30]}
  - real_zero: {free: [0.3, 30]}
  - real_zero: {free: [0.3, 30]}
prefilter:
  synthesize: {numerator_degree: 2, denominator_degree: 3}
realization: {rolloff: double_pole, wf_rad_s: 300}
