# Quadrotor roll attitude loop, as printed in the 2016 MSc thesis (chapter
# 4.1.2): plant eq. 15a/15b (Ixx, Table 2 ranges); the thesis designs pitch
# only and states that roll is identical, so the design frequencies, specs
# (eq. 16, 18, 19), controller (eq. 20) and prefilter (eq. 21) are pitch's.
#
# Choices (see README, "The thesis design"):
# - eq. 15a's km is the motor time constant: 1/(km*s + 1), km = 0.1 s +-25 %.
# - eq. 16 and 19 print the prefilter IPF inside the feedback specs; in
#   standard QFT the prefilter sits outside the loop and enters only the
#   tracking spec, which is what this spec does.
qft: 1
name: quadrotor roll attitude (thesis eq. 15, 16-21)
plant:
  expression: "1/(Ixx*s^2*(km*s + 1))"
  parameters:
    Ixx: {nominal: 12.3e-3, range: ["-25%", "+25%"], points: 6}
    km:  {nominal: 0.1,     range: ["-25%", "+25%"], points: 6}
frequencies: [0.01, 0.06, 1, 5, 10, 20, 50, 100, 200, 400]
specs:
  - {type: stability, weight: 1.2}
  - type: tracking
    lower: "(7.5*s + 750)/((s + 7.5)*(s^2 + 20*s + 100))"
    upper: "(100*s + 200)/((s + 2)*(s^2 + 20*s + 100))"
  - {type: input_disturbance, weight: 1.2}
controller: "0.052*s^2 + 1.3*s + 5.2 + 2.6/s"
prefilter: "(100*s + 7500)/((s + 5)*(s + 20))"
