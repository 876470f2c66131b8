# Quadrotor pitch attitude with five uncertain parameters, each changing the
# template (6 points each: 6^5 = 7776 grid plants + the nominal = 7777 plants):
# - Iyy: pitch inertia (kg m^2), eq. 14a's 1/(Iyy s^2), +-25 %;
# - km:  motor time constant (s), 1/(km s + 1), +-25 %;
# - wg:  cutoff of the first-order gyro low-pass filter in the loop (rad/s),
#        60 .. 250 rad/s (ArduCopter's INS_GYRO_FILTER default is 20 Hz = 126 rad/s);
# - wb, zb: frequency (rad/s) and damping of a lightly damped arm-bending mode,
#        700 .. 1400 rad/s (110 .. 220 Hz) and 0.02 .. 0.1.
# Specs and design frequencies are those of specs/pitch_search.yaml (the thesis problem); the
# search structure adds two elements (see below): `qft design specs/pitch_5param.yaml --auto --out DIR`.
# A dead time is not among the parameters: with one the checker decides each
# plant's stability by its own Nyquist count (no batched path), minutes at this size.
qft: 1
name: quadrotor pitch attitude, five uncertain parameters
plant:
  expression: "1/(Iyy*s^2*(km*s + 1)*(s/wg + 1)*(s^2/wb^2 + 2*zb*s/wb + 1))"
  parameters:
    Iyy: {nominal: 12.3e-3, range: ["-25%", "+25%"], points: 6}
    km:  {nominal: 0.1,     range: ["-25%", "+25%"], points: 6}
    wg:  {nominal: 126,     range: [60, 250],        points: 6, spacing: log}
    wb:  {nominal: 1000,    range: [700, 1400],      points: 6, spacing: log}
    zb:  {nominal: 0.05,    range: [0.02, 0.1],      points: 6, spacing: log}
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
  # Beyond pitch_search.yaml's structure (issue 12): a second-order lead (a notch element
  # with zeta_zero > zeta_pole) and a real pole. With the three zeros alone the best shape
  # found on the 33-plant corner family (2 points per parameter + nominal; differential
  # evolution over the shape, every stabilizing gain) still misses tracking at 400 rad/s by
  # 0.45 dB: there the plant spread (22.64 dB) exceeds |TU|/|TL| (22.24 dB), so |L0(j400)|
  # must stay above about -38 dB, which the 3-zero shape cannot do while stable. With these
  # two elements,
  #   C = 0.5986 (s/10.332+1)(s/2.1596+1)(s/0.92396+1)/s
  #       * (s^2/453.44^2 + 2*5.569 s/453.44 + 1)/(s^2/453.44^2 + 2*0.457 s/453.44 + 1)/(s/93.006+1)
  # (found on the corners) passes `qft design specs/pitch_5param.yaml --controller ...` on all
  # 7777 plants (margins +0.00 dB stability and tracking, +0.68 dB input disturbance, no
  # prefilter). The requirements (specs, weights, frequencies, ranges) are unchanged.
  # --auto (coarse-to-fine since session 20: reduced family of 105 hull-vertex and corner plants,
  # cuts, full check on all 7777) still finds no design in 60 s. In the default posing this
  # controller's shape has no admissible stabilizing gain: the search keeps the loop's spread
  # within 80 % of the corridor (in dB) when a prefilter is synthesized, and at 400 rad/s the
  # plant spread alone (22.64 dB) exceeds it (17.8 dB): its stabilizing gains sit 14.3 dB deep in
  # the forbidden ones. With the whole corridor and the 0.2 dB weight margin, 1.0 dB deep; with
  # the whole corridor and no margins it admits the gains [0.5973, 0.6092] (0.17 dB wide).
  - notch: {wn: {free: [100, 1000]}, zeta_zero: {free: [0.1, 10]}, zeta_pole: {free: [0.05, 1]}}
  - real_pole: {free: [10, 1000]}
prefilter:
  synthesize: {numerator_degree: 2, denominator_degree: 3}
realization: {rolloff: double_pole, wf_rad_s: 300}
