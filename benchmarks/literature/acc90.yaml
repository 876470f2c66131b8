# ACC'90 benchmark (Martinez-Forte and Cervera), posed as QFTbx poses it.
# Source (as QFTbx cites it): Martinez-Forte and Cervera, IJRNC 31 (2021), sec. 4.2; structure and box of Nataraj and Kubal, IJRNC 17 (2007), ex. 4.1; benchmark of Wie and Bernstein (ACC 1990).
# QFTbx data: Isaac-Martinez-Forte/QFTbx, examples/acc90.qft at commit 24d182ba020925ae53d8595f79d603b209c4d6ab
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
name: "ACC'90 benchmark (Martinez-Forte and Cervera)"
plant:
  expression: "ev/(s^2*(s^2 + 0.01*s + 2*ev))"
  parameters:
    ev: {nominal: 0.5, range: [0.5, 2], points: 625}
frequencies: [0.1, 0.98, 0.99, 1, 2, 5, 7, 8.5, 10, 15, 20, 100]
specs:
  - {type: stability, weight: 1.75}  # QFTbx band [0.001, 1000000] rad/s
# QFTbx controller: k*prod(s + z_i)/prod(s + p_j) (ZeroPoleGain, real zeros and poles only).
# qft writes it as gain*prod(s/z_i + 1)/prod(s/p_j + 1), so gain = k*prod(z)/prod(p), and
# qft's reported high-frequency gain lim s^r C(s) (r = poles - zeros) is QFTbx's k.
controller:
  - gain: {auto: [10000000, 10000000000], of: high_frequency}   # QFTbx's gain box on k = lim s^r C(s)
  - real_zero: {free: [0.007514, 0.142766]}
  - real_zero: {free: [0.02406, 0.45714]}
  - real_zero: {free: [0.3869, 7.3511]}
  - real_pole: {free: [5.066, 96.254]}
  - real_pole: {free: [7.202, 136.838]}
  - real_pole: {free: [31.88, 605.72]}
  - real_pole: {free: [39.79, 756.01]}
