# QFT Toolbox (Borghesani, Chait, Yaniv) example 2, as restated in the qft
# issue tracker: P = k a / (s (s + a)), k and a in [1, 10] (25 points each,
# nominal k = a = 1); robust stability W = 1.2; tracking between TL and TU;
# design frequencies {0.1, 0.5, 1, 2, 15, 100} rad/s.  Controller structure
# C = K (s + z)/(s + p), written as gain * lead_lag so that the high-frequency
# gain is K.  Published certified minima (interval branch and bound, QFTbx):
# K = 568.4 with the bounds at the design frequencies only, K = 1297.9 with
# the stability margin enforced up to 1e6 rad/s.
qft: 1
name: QFT Toolbox example 2
plant:
  expression: "k*a/(s*(s + a))"
  parameters:
    k: {nominal: 1, range: [1, 10], points: 25}
    a: {nominal: 1, range: [1, 10], points: 25}
frequencies: [0.1, 0.5, 1, 2, 15, 100]
specs:
  - {type: stability, weight: 1.2}
  - type: tracking
    lower: "120/(s^3 + 17*s^2 + 82*s + 120)"
    upper: "0.6584*(s + 30)/(s^2 + 4*s + 19.752)"
controller:
  - gain: auto
  - lead_lag: {zero: {free: [0.1, 1000]}, pole: {free: [0.1, 10000]}}
prefilter:
  synthesize: {numerator_degree: 1, denominator_degree: 2}
