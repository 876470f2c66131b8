# ACC'90 benchmark (QFT Toolbox example 5), margin at every frequency (QFTbx extended), posed as QFTbx poses it.
# Source (as QFTbx cites it): Borghesani, Chait and Yaniv, QFT Toolbox manual, example 5 (p. 5-7, demo qftex5.m); the sensitivity bound 0.2 up to 0.05 rad/s is QFTbx's addition.
# QFTbx data: Isaac-Martinez-Forte/QFTbx, examples/acc90-toolbox-extended.qft at commit 24d182ba020925ae53d8595f79d603b209c4d6ab
#   (inputs: plant, parameter box, design frequencies, specification slots and bands, controller box;
#   QFTbx's result under <results><loop-shaping>), and examples/README.md at 0654f760c715d77b67b82e66bd9398c13eae5a5f.
# Extended variant of acc90-toolbox.yaml: QFTbx asks the stability margin from 0.0001 to 1e6 rad/s
#   and adds the frequencies where its design exceeded it; every other spec keeps its band.
# Mapping (see README.md here): QFTbx slot 'Stability' |L/(1+L)| <= W -> stability;
#   'TrackingLower'/'TrackingUpper' without a prefilter -> tracking (qft judges the spread
#   max|T|/min|T| <= |TU|/|TL| when no prefilter is given, QFTbx's tracking boundary);
#   'OutputDisturbance' |1/(1+L)| -> output_disturbance; 'InputDisturbance' |P/(1+L)| -> input_disturbance.
#   A QFTbx spec applies at the design frequencies inside its band [min, max]: the spec's 'frequencies'.
# Parameter grid: QFTbx's sweep, linear, both ends included (checked against its templates);
#   qft adds the nominal plant as row 0 when it is not on the grid.
qft: 1
name: "ACC'90 benchmark (QFT Toolbox example 5), margin at every frequency (QFTbx extended)"
plant:
  expression: "ev/(s^2*(s^2 + 2*ev))"
  parameters:
    ev: {nominal: 0.5, range: [0.5, 2], points: 602}
frequencies: [0.01, 0.05, 0.1, 0.1514, 0.166, 0.1738, 0.1778, 0.1862, 0.1906, 0.2042, 0.2291, 0.9, 0.99, 1.01, 1.5, 2.01, 20]
specs:
  - {type: stability, weight: 2.25}  # QFTbx band [0.0001, 1000000] rad/s
  - {type: output_disturbance, weight: 0.2, frequencies: [0.01, 0.05]}  # QFTbx band [0.01, 0.05] rad/s
# QFTbx controller: k*prod(s + z_i)/prod(s + p_j) (ZeroPoleGain, real zeros and poles only).
# qft writes it as gain*prod(s/z_i + 1)/prod(s/p_j + 1), so gain = k*prod(z)/prod(p), and
# qft's reported high-frequency gain lim s^r C(s) (r = poles - zeros) is QFTbx's k.
controller:
  - gain: {auto: [0.0001, 10], of: high_frequency}   # QFTbx's gain box on k = lim s^r C(s)
  - real_zero: {free: [0.01, 10]}
  - real_pole: {free: [0.01, 10]}
  - real_pole: {free: [0.01, 10]}
