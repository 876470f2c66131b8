# DC motor, Horowitz-Sidi 1972 corridor (Bryant and Halikias 1995), posed as QFTbx poses it.
# Source (as QFTbx cites it): Bryant and Halikias 1995, over Horowitz and Sidi 1972 (margin 1.2 added by QFTbx, as Tharewal 3.3 does).
# QFTbx data: Isaac-Martinez-Forte/QFTbx, examples/dcm-hs72.qft at commit 24d182ba020925ae53d8595f79d603b209c4d6ab
#   (inputs: plant, parameter box, design frequencies, specification slots and bands, controller box;
#   QFTbx's result under <results><loop-shaping>), and examples/README.md at 0654f760c715d77b67b82e66bd9398c13eae5a5f.
# Mapping (see README.md here): QFTbx slot 'Stability' |L/(1+L)| <= W -> stability;
#   'TrackingLower'/'TrackingUpper' without a prefilter -> tracking (qft judges the spread
#   max|T|/min|T| <= |TU|/|TL| when no prefilter is given, QFTbx's tracking boundary);
#   'OutputDisturbance' |1/(1+L)| -> output_disturbance; 'InputDisturbance' |P/(1+L)| -> input_disturbance.
#   A QFTbx spec applies at the design frequencies inside its band [min, max]: the spec's 'frequencies'.
# Parameter grid: QFTbx's sweep, linear, both ends included (checked against its templates);
#   qft adds the nominal plant as row 0 when it is not on the grid.
qft: 1
name: "DC motor, Horowitz-Sidi 1972 corridor (Bryant and Halikias 1995)"
plant:
  expression: "k*a/(s*(s + a))"
  parameters:
    k: {nominal: 1, range: [1, 10], points: 25}
    a: {nominal: 1, range: [1, 10], points: 25}
frequencies: [0.01, 0.0162, 0.0264, 0.0428, 0.0695, 0.1129, 0.1833, 0.2976, 0.4833, 0.7847, 1.2742, 2.0691, 3.3597, 5.4553, 8.8582, 14.3837, 23.3559, 37.9246, 61.5809, 99.9933, 162.3662, 263.6455, 428.1]
specs:
  - {type: stability, weight: 1.2}  # QFTbx band [0.01, 428.1] rad/s
  - {type: tracking, lower: "1/(s + 1)^2", upper: "1.5/(s + 1.5)"}  # QFTbx band [0.01, 428.1] rad/s
# QFTbx controller: k*prod(s + z_i)/prod(s + p_j) (ZeroPoleGain, real zeros and poles only).
# qft writes it as gain*prod(s/z_i + 1)/prod(s/p_j + 1), so gain = k*prod(z)/prod(p), and
# qft's reported high-frequency gain lim s^r C(s) (r = poles - zeros) is QFTbx's k.
controller:
  - gain: auto   # QFTbx gain range on k: not read from this file (README.md); not expressible anyway
  - real_zero: {free: [0.01, 1000]}
  - real_pole: {free: [0.01, 1000]}
  - real_pole: {free: [0.01, 1000]}
