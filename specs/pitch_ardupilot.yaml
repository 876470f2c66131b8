# The thesis pitch problem (specs/pitch.yaml: plant, ranges, frequencies and specs unchanged)
# designed for the ArduCopter attitude cascade as its firmware runs it (qft/stack/ardupilot.py; the
# sources and every assumption are in docs/flight_stacks.md), at 400 Hz.
#
# Designed by `qft design --auto` (seed 0, 30 s budget) from this file with ATC_ANG_PIT_P, ATC_RAT_PIT_P, _I, _D and ATC_INPUT_TC
# and setpoint_prefilter set to `auto`; the values below are what it wrote.
# With the stack's shipped filter defaults the search finds no design: every gain set that meets
# the bounds leaves the nominal loop unstable (the filters' phase lag at 5-20 rad/s). The least
# change along raising the filter cutoffs together that the search found workable is
# INS_GYRO_FILTER = ATC_RAT_PIT_FLTT = ATC_RAT_PIT_FLTD = 40 Hz (shipped defaults 20 Hz); 30 Hz / 60 Hz were not enough. That change is the only filter setting
# here that differs from the stack's defaults.
# The tracking corridor's lower edge falls only 40 dB/decade, so the stack's own setpoint path
# cannot follow it up to 400 rad/s: setpoint_prefilter is the extra filter on the attitude
# setpoint (the C header of `qft export`, run where the setpoint is produced).
qft: 1
name: quadrotor pitch attitude, ArduCopter cascade at 400 Hz
plant:
  expression: 1/(Iyy*s^2*(km*s + 1))
  parameters:
    Iyy:
      nominal: 0.0123
      range:
      - -25%
      - +25%
      points: 6
    km:
      nominal: 0.1
      range:
      - -25%
      - +25%
      points: 6
frequencies:
- 0.01
- 0.06
- 1
- 5
- 10
- 20
- 50
- 100
- 200
- 400
specs:
- type: stability
  weight: 1.2
- type: tracking
  lower: (7.5*s + 750)/((s + 7.5)*(s^2 + 20*s + 100))
  upper: (100*s + 200)/((s + 2)*(s^2 + 20*s + 100))
- type: input_disturbance
  weight: 1.2
vehicle:
  axis: pitch
  frame: x
  arm_length_m: 0.26
  kT: 1.5e-06
  kQ: 2.5e-08
  max_motor_speed_rad_s: 2030
  imax: 0.5
stack:
  name: ardupilot
  parameters:
    ATC_ANG_PIT_P: 3.77106
    ATC_RAT_PIT_P: 0.103727
    ATC_RAT_PIT_I: 0.0174865
    ATC_RAT_PIT_D: 0.0139085
    ATC_RAT_PIT_FF: 0.0
    ATC_RAT_PIT_IMAX: 0.5
    ATC_RAT_PIT_FLTT: 40.0
    ATC_RAT_PIT_FLTE: 0.0
    ATC_RAT_PIT_FLTD: 40.0
    ATC_RAT_PIT_SMAX: 0.0
    ATC_RATE_FF_ENAB: 1.0
    ATC_INPUT_TC: 0.442584
    INS_GYRO_FILTER: 40.0
    INS_GYRO_RATE: 0.0
    INS_HNTCH_ENABLE: 0.0
    SCHED_LOOP_RATE: 400.0
    MOT_BAT_VOLT_MAX: 0.0
  setpoint_prefilter: (0.0003177188567283032*s^4 + 0.02471361356724883*s^3 + 2.0587380653171428*s^2 +
    5.161627538653424*s + 1.0)/(8.931376724771342e-05*s^4 + 0.05770370934222453*s^3 + 1.2451974948003326*s^2
    + 4.9851054142674585*s + 1.0)
