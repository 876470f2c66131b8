# The thesis pitch problem (specs/pitch.yaml: plant, ranges, frequencies and specs unchanged)
# designed for the PX4 attitude cascade as its firmware runs it (qft/stack/px4.py; the
# sources and every assumption are in docs/flight_stacks.md), at 400 Hz.
#
# Designed by `qft design --auto` (seed 0, 30 s budget) from this file with MC_PITCH_P, MC_PITCHRATE_P, _I and _D
# and setpoint_prefilter set to `auto`; the values below are what it wrote.
# With the stack's shipped filter defaults the search finds no design: every gain set that meets
# the bounds leaves the nominal loop unstable (the filters' phase lag at 5-20 rad/s). The least
# change along raising the filter cutoffs together that the search found workable is
# IMU_GYRO_CUTOFF = 80 Hz, IMU_DGYRO_CUTOFF = 40 Hz (shipped defaults 40 Hz and 20 Hz); 30 Hz / 60 Hz were not enough. That change is the only filter setting
# here that differs from the stack's defaults.
# The tracking corridor's lower edge falls only 40 dB/decade, so the stack's own setpoint path
# cannot follow it up to 400 rad/s: setpoint_prefilter is the extra filter on the attitude
# setpoint (the C header of `qft export`, run where the setpoint is produced).
qft: 1
name: quadrotor pitch attitude, PX4 cascade at 400 Hz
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
  name: px4
  parameters:
    MC_PITCH_P: 0.5
    MC_PITCHRATE_P: 0.140801
    MC_PITCHRATE_I: 0.291337
    MC_PITCHRATE_D: 0.0101332
    MC_PITCHRATE_FF: 0.0
    MC_PITCHRATE_K: 1.0
    MC_PR_INT_LIM: 0.3
    IMU_GYRO_CUTOFF: 80.0
    IMU_DGYRO_CUTOFF: 40.0
    IMU_GYRO_RATEMAX: 400.0
    IMU_GYRO_NF0_FRQ: 0.0
    THR_MDL_FAC: 0.0
  setpoint_prefilter: (0.0006881961952771968*s^4 + 0.0637187229943405*s^3 + 0.8634530464767359*s^2 + 2.440271976399331*s
    + 1.0)/(1.0668293385459724e-05*s^4 + 0.006580862682125646*s^3 + 0.12317972855071245*s^2 + 0.7082205341506552*s
    + 1.0)
  imu_raw_rate_hz: 1000.0
