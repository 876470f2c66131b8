# Unstable plant, Tharewal 3.6, margin at every frequency (QFTbx extended), posed as QFTbx poses it.
# Source (as QFTbx cites it): Tharewal 2005, ex. 3.6 (p. 47-48), against Chen and Ballance's hand design.
# QFTbx data: Isaac-Martinez-Forte/QFTbx, examples/unstable-extended.qft at commit 24d182ba020925ae53d8595f79d603b209c4d6ab
#   (inputs: plant, parameter box, design frequencies, specification slots and bands, controller box;
#   QFTbx's result under <results><loop-shaping>), and examples/README.md at 0654f760c715d77b67b82e66bd9398c13eae5a5f.
# Extended variant of unstable.yaml: QFTbx asks the stability margin from 0.001 to 1e6 rad/s
#   and adds the frequencies where its design exceeded it; every other spec keeps its band.
# Mapping (see README.md here): QFTbx slot 'Stability' |L/(1+L)| <= W -> stability;
#   'TrackingLower'/'TrackingUpper' without a prefilter -> tracking (qft judges the spread
#   max|T|/min|T| <= |TU|/|TL| when no prefilter is given, QFTbx's tracking boundary);
#   'OutputDisturbance' |1/(1+L)| -> output_disturbance; 'InputDisturbance' |P/(1+L)| -> input_disturbance.
#   A QFTbx spec applies at the design frequencies inside its band [min, max]: the spec's 'frequencies'.
# Parameter grid: QFTbx's sweep, linear, both ends included (checked against its templates);
#   qft adds the nominal plant as row 0 when it is not on the grid.
qft: 1
name: "Unstable plant, Tharewal 3.6, margin at every frequency (QFTbx extended)"
plant:
  expression: "k*(s + a)/(s*(s - 2.5))"
  parameters:
    k: {nominal: 1, range: [1, 10], points: 25}
    a: {nominal: 1, range: [0.1, 1], points: 25}
frequencies: [0.1, 1, 2, 2.138, 6, 50]
specs:
  - {type: stability, weight: 2.1}  # QFTbx band [0.001, 1000000] rad/s
# QFTbx controller: k*prod(s + z_i)/prod(s + p_j) (ZeroPoleGain, real zeros and poles only).
# qft writes it as gain*prod(s/z_i + 1)/prod(s/p_j + 1), so gain = k*prod(z)/prod(p), and
# qft's reported high-frequency gain lim s^r C(s) (r = poles - zeros) is QFTbx's k.
controller:
  - gain: {auto: [0.01, 100000000]}   # QFTbx gain range [0.01, 100000000] (a static gain: k itself)
