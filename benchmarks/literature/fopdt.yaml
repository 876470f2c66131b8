# First order plus delay (Pade), Purohit et al. 2016 exp. 4.3, posed as QFTbx poses it.
# Source (as QFTbx cites it): Purohit, Goldsztejn, Jermann, Granvilliers, Goualard and Nataraj, IJRNC 2016, exp. 4.3 (p. 15-16).
# QFTbx data: Isaac-Martinez-Forte/QFTbx, examples/fopdt.qft at commit 24d182ba020925ae53d8595f79d603b209c4d6ab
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
name: "First order plus delay (Pade), Purohit et al. 2016 exp. 4.3"
plant:
  expression: "k*(1 - td*s/2)/((s + a)*(1 + td*s/2))"
  parameters:
    k: {nominal: 2, range: [1, 3], points: 9}
    a: {nominal: 1.5, range: [1, 2], points: 9}
    td: {nominal: 0.1, range: [0.08, 0.12], points: 9}
frequencies: [0.1, 0.2, 0.5, 1, 2, 5, 8, 10, 50]
specs:
  - {type: stability, weight: 1.2}  # QFTbx band [0.1, 50] rad/s
  - {type: tracking, lower: "9/(s^3 + 7*s^2 + 15*s + 9)", upper: "4/(s^2 + 3.3*s + 4)"}  # QFTbx band [0.1, 50] rad/s
# QFTbx controller: k*prod(s + z_i)/prod(s + p_j) (ZeroPoleGain, real zeros and poles only).
# qft writes it as gain*prod(s/z_i + 1)/prod(s/p_j + 1), so gain = k*prod(z)/prod(p), and
# qft's reported high-frequency gain lim s^r C(s) (r = poles - zeros) is QFTbx's k.
controller:
  - gain: {auto: [0.01, 100000000], of: high_frequency}   # QFTbx's gain box on k = lim s^r C(s)
  - real_zero: {free: [0.01, 1000]}
  - real_zero: {free: [0.01, 1000]}
  - real_pole: {free: [0.01, 1000]}
