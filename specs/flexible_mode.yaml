# A rigid body with one lightly damped flexible mode, four uncertain
# parameters sampled at 3 points each (81 grid plants, the nominal among them):
#
#   P(s) = k/(J s^2) * wn^2/(s^2 + 2 zeta wn s + wn^2)
#
# The controller below is a lead with three notches tuned *exactly* at the
# grid's mode frequencies wn = 40, 50, 60 rad/s (zero damping 0.01, the
# lightest mode damping of the box).  Every grid plant has its mode cancelled
# by one notch, so `qft check` PASSES (+1.8 dB on the dense grid, all 81
# closed loops stable).  A plant between grid points, wn = 45 rad/s say, keeps
# its resonance (peak 1/(2 zeta) = 50 at zeta = 0.01) and the notches at 40
# and 50 rad/s do not cover it: |T| far above W, and closed loops unstable.
# `qft.certify.box.certify_box` refutes the design with such a plant.
#
# A design for the same plant that holds over the whole box (gain-stabilized:
# a lower crossover, a lead and a double roll-off at 30 rad/s, so the
# resonance stays far inside |L| < 1; +1.8 dB):
#
#   C(s) = 0.015 (s/0.5 + 1)/(s/10 + 1)/(s/30 + 1)^2
#
# tests/test_certify_box.py proves it over the box with certify_box.
qft: 1
name: rigid body with a flexible mode, notches at the grid's mode frequencies
plant:
  expression: "k/(J*s^2) * (wn^2)/(s^2 + 2*zeta*wn*s + wn^2)"
  parameters:
    k:    {nominal: 1.0,  range: [0.9, 1.1],     points: 3}
    J:    {nominal: 0.01, range: [0.009, 0.011], points: 3}
    wn:   {nominal: 50,   range: [40, 60],       points: 3}
    zeta: {nominal: 0.03, range: [0.01, 0.05],   points: 3}
frequencies: [0.5, 1, 2, 5, 10, 20, 40, 50, 60, 100]
specs:
  - {type: stability, weight: 1.5}
controller:
  - gain: 0.1
  - lead_lag: {zero: 1.5, pole: 30}
  - notch: {wn: 40, zeta_zero: 0.01, zeta_pole: 0.1}
  - notch: {wn: 50, zeta_zero: 0.01, zeta_pole: 0.1}
  - notch: {wn: 60, zeta_zero: 0.01, zeta_pole: 0.1}
