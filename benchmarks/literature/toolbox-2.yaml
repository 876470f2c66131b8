# QFT Toolbox example 2, posed as QFTbx poses it.
# Source (as QFTbx cites it): Borghesani, Chait and Yaniv, QFT Toolbox manual, example 2.
# QFTbx data: Isaac-Martinez-Forte/QFTbx, examples/toolbox-2.qft at commit 0654f760c715d77b67b82e66bd9398c13eae5a5f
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
name: "QFT Toolbox example 2"
plant:
  expression: "k*a/(s*(s + a))"
  parameters:
    k: {nominal: 1, range: [1, 10], points: 25}
    a: {nominal: 1, range: [1, 10], points: 25}
frequencies: [0.1, 0.5, 1, 2, 15, 100]
specs:
  - {type: stability, weight: 1.2}  # QFTbx band [0.1, 100] rad/s
  - {type: tracking, lower: "120/(s^3 + 17*s^2 + 82*s + 120)", upper: "0.6584*(s + 30)/(s^2 + 4*s + 19.752)"}  # QFTbx band [0.1, 100] rad/s
# QFTbx controller: k*prod(s + z_i)/prod(s + p_j) (ZeroPoleGain, real zeros and poles only).
# qft writes it as gain*prod(s/z_i + 1)/prod(s/p_j + 1), so gain = k*prod(z)/prod(p), and
# qft's reported high-frequency gain lim s^r C(s) (r = poles - zeros) is QFTbx's k.
controller:
  - gain: {auto: [1, 1000000], of: high_frequency}   # QFTbx's gain box on k = lim s^r C(s)
  - real_zero: {free: [0.01, 1000]}
  - real_pole: {free: [0.01, 1000]}
