# QFT Toolbox example 2 (specs/toolbox_ex2.yaml) designed automatically:
#   qft design specs/toolbox_ex2.yaml --auto --seed 1 --time-budget 60 --tracking-share 1 --out out/ex2
# C = K (s + z)/(s + p) with the stability margin and the tracking spread enforced on dense
# grids (the default), F from the LP prefilter synthesis.  See README, "Automatic design".
# Designed by `qft design --auto` (seed 1, dense); realized high-frequency gain 1572.43 (lim s^0 C(s)).
qft: 1
name: QFT Toolbox example 2
plant:
  expression: k*a/(s*(s + a))
  parameters:
    k:
      nominal: 1
      range:
      - 1
      - 10
      points: 25
    a:
      nominal: 1
      range:
      - 1
      - 10
      points: 25
frequencies:
- 0.1
- 0.5
- 1
- 2
- 15
- 100
specs:
- type: stability
  weight: 1.2
- type: tracking
  lower: 120/(s^3 + 17*s^2 + 82*s + 120)
  upper: 0.6584*(s + 30)/(s^2 + 4*s + 19.752)
controller:
- gain: 14.483660249411205
- lead_lag:
    zero: 3.467596327513366
    pole: 376.4627506934752
prefilter: (0.01914611286520655*s + 1.0)/(0.040933789834695894*s^2 + 0.4279095671330317*s + 1.0)
