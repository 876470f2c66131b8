# MSF desalination plant, Tharewal 4.4, posed as QFTbx poses it.
# Source (as QFTbx cites it): Tharewal 2005, ex. 4.4 (p. 68-72), over the model of Ismail; tracking added by Tharewal.
# QFTbx data: Isaac-Martinez-Forte/QFTbx, examples/msf.qft at commit 0654f760c715d77b67b82e66bd9398c13eae5a5f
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
name: "MSF desalination plant, Tharewal 4.4"
plant:
  expression: "k*(1 + T1*s)/((1 + T2*s)*(1 + T3*s))"
  parameters:
    k: {nominal: 54, range: [32, 76], points: 5}
    T1: {nominal: 20.32, range: [12, 28], points: 5}
    T2: {nominal: 18.3, range: [11, 26], points: 5}
    T3: {nominal: 7.2, range: [4, 10], points: 5}
frequencies: [0.01, 0.098, 0.309, 0.97, 9.558, 30]
specs:
  - {type: stability, weight: 1.2}  # QFTbx band [0.01, 30] rad/s
  - {type: tracking, lower: "60.44/(s^3 + 13.5*s^2 + 50.94*s + 60.44)", upper: "(16.32*s + 197.9)/(12.12*s^2 + 64.65*s + 197.9)"}  # QFTbx band [0.01, 30] rad/s
# QFTbx controller: k*prod(s + z_i)/prod(s + p_j) (ZeroPoleGain, real zeros and poles only).
# qft writes it as gain*prod(s/z_i + 1)/prod(s/p_j + 1), so gain = k*prod(z)/prod(p), and
# qft's reported high-frequency gain lim s^r C(s) (r = poles - zeros) is QFTbx's k.
controller:
  - gain: {auto: [0.01, 100000000], of: high_frequency}   # QFTbx's gain box on k = lim s^r C(s)
  - real_zero: {free: [0.01, 1000]}
  - real_pole: {free: [0.01, 1000]}
  - real_pole: {free: [0.01, 1000]}
