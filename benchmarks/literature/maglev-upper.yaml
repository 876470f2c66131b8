# Magnetic levitation, unstable side (Purohit et al. 2016 exp. 4.2), posed as QFTbx poses it.
# Source (as QFTbx cites it): Purohit, Goldsztejn, Jermann, Granvilliers, Goualard and Nataraj, IJRNC 2016, exp. 4.2 (p. 12-13).
# QFTbx data: Isaac-Martinez-Forte/QFTbx, examples/maglev-upper.qft at commit 24d182ba020925ae53d8595f79d603b209c4d6ab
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
name: "Magnetic levitation, unstable side (Purohit et al. 2016 exp. 4.2)"
plant:
  expression: "k/(s^2 - a)"
  parameters:
    k: {nominal: 1063.5, range: [1021, 1106], points: 25}
    a: {nominal: 430.25, range: [382, 478.5], points: 25}
frequencies: [0.1, 1, 1.5, 2, 2.5, 3, 3.66, 5.5, 10, 20, 30]
specs:
  - {type: stability, weight: 1.2}  # QFTbx band [0.1, 30] rad/s
  - {type: tracking, lower: "916.3/(s^3 + 39.76*s^2 + 354.9*s + 916.3)", upper: "(1.722*s + 68.89)/(s^2 + 16.6*s + 68.89)"}  # QFTbx band [0.1, 30] rad/s
# QFTbx controller: k*prod(s + z_i)/prod(s + p_j) (ZeroPoleGain, real zeros and poles only).
# qft writes it as gain*prod(s/z_i + 1)/prod(s/p_j + 1), so gain = k*prod(z)/prod(p), and
# qft's reported high-frequency gain lim s^r C(s) (r = poles - zeros) is QFTbx's k.
controller:
  - gain: {auto: [0.01, 100000000], of: high_frequency}   # QFTbx's gain box on k = lim s^r C(s)
  - real_zero: {free: [0.01, 1000]}
  - real_pole: {free: [0.01, 1000]}
