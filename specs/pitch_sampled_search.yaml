# The thesis pitch problem (plant, ranges, frequencies and specs of specs/pitch.yaml), designed for
# the processor that runs it: 400 Hz, zero-order hold, one sample of computation delay, Tustin.
# The implementation block makes the design a sampled-data one (qft/implementation.py): every plant
# is its exact zero-order-hold equivalent, and bounds, the search and the checker work in the
# w-plane, so the exported discrete controller passes by construction (see specs/pitch_sampled.yaml,
# the result of:  qft design specs/pitch_sampled_search.yaml --auto --seed 1 --out out/sampled).
qft: 1
name: quadrotor pitch attitude, sampled-data automatic design at 400 Hz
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
controller:
  - gain: auto
  - integrator: 1
  - real_zero: {free: [0.1, 100]}
  - real_zero: {free: [0.1, 100]}
  - real_zero: {free: [0.1, 100]}
prefilter:
  synthesize: {numerator_degree: 2, denominator_degree: 3}
realization: {rolloff: double_pole, wf_rad_s: 300}
implementation:
  rate_hz: 400
  delay_samples: 1
