# QFT Toolbox example 1, posed as QFTbx poses it.
# Source (as QFTbx cites it): Borghesani, Chait and Yaniv, QFT Frequency Domain Control Design Toolbox manual, example 1.
# QFTbx data: Isaac-Martinez-Forte/QFTbx, examples/toolbox-1.qft at commit 0654f760c715d77b67b82e66bd9398c13eae5a5f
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
name: "QFT Toolbox example 1"
plant:
  expression: "k/((s + a)*(s + b))"
  parameters:
    k: {nominal: 1, range: [1, 10], points: 9}
    a: {nominal: 1, range: [1, 5], points: 9}
    b: {nominal: 20, range: [20, 30], points: 9}
frequencies: [0.1, 5, 10, 100]
specs:
  - {type: stability, weight: 1.2}  # QFTbx band [0.1, 100] rad/s
  - {type: output_disturbance, weight: "0.02*(s^3 + 64*s^2 + 748*s + 2400)/(s^2 + 14.4*s + 169)", frequencies: [0.1, 5, 10]}  # QFTbx band [0.1, 10] rad/s
  - {type: input_disturbance, weight: 0.01, frequencies: [0.1, 5, 10]}  # QFTbx band [0.1, 50] rad/s
# QFTbx controller: k*prod(s + z_i)/prod(s + p_j) (ZeroPoleGain, real zeros and poles only).
# qft writes it as gain*prod(s/z_i + 1)/prod(s/p_j + 1), so gain = k*prod(z)/prod(p), and
# qft's reported high-frequency gain lim s^r C(s) (r = poles - zeros) is QFTbx's k.
controller:
  - gain: {auto: [1, 1000000], of: high_frequency}   # QFTbx's gain box on k = lim s^r C(s)
  - real_zero: {free: [0.01, 1000]}
  - real_pole: {free: [0.01, 1000]}
