# DC motor, Purohit et al. 2016 exp. 4.1, posed as QFTbx poses it.
# Source (as QFTbx cites it): Purohit, Goldsztejn, Jermann, Granvilliers, Goualard and Nataraj, IJRNC 2016, exp. 4.1 (p. 10-12).
# QFTbx data: Isaac-Martinez-Forte/QFTbx, examples/dcm-ka-w8.qft at commit 0654f760c715d77b67b82e66bd9398c13eae5a5f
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
name: "DC motor, Purohit et al. 2016 exp. 4.1"
plant:
  expression: "k*a/(s*(s + a))"
  parameters:
    k: {nominal: 1, range: [1, 10], points: 25}
    a: {nominal: 1, range: [1, 10], points: 25}
frequencies: [0.5, 1, 2, 3, 5, 10, 30, 60]
specs:
  - {type: stability, weight: 1.2}  # QFTbx band [0.5, 60] rad/s
  - {type: tracking, lower: "120/(s^3 + 17*s^2 + 82*s + 120)", upper: "0.6584*(s + 30)/(s^2 + 4*s + 19.752)"}  # QFTbx band [0.5, 60] rad/s
# QFTbx controller: k*prod(s + z_i)/prod(s + p_j) (ZeroPoleGain, real zeros and poles only).
# qft writes it as gain*prod(s/z_i + 1)/prod(s/p_j + 1), so gain = k*prod(z)/prod(p), and
# qft's reported high-frequency gain lim s^r C(s) (r = poles - zeros) is QFTbx's k.
controller:
  - gain: {auto: [0.01, 100000000], of: high_frequency}   # QFTbx's gain box on k = lim s^r C(s)
  - real_zero: {free: [0.01, 1000]}
  - real_zero: {free: [0.01, 1000]}
  - real_pole: {free: [0.01, 1000]}
