# Nonlinear flight of the thesis quadrotor (chapter 3, Table 2; section 5.1) with the QFT
# attitude design of `design`, exported to discrete filters at 400 Hz and flown as such.
# Assumptions not in the thesis (documented in README, "Flight simulation"):
# - max_motor_speed_rad_s (2030 rad/s: twice the hover thrust);
# - the fuzzy membership breakpoints (the thesis gives them only as figures): triangles
#   crossing at 0.5, error steps 3 m (X, Y) and 1 m (Z), rate step 1 m/s (so that error 0,
#   rate 0.5 m/s fires rules 1 and 2 at 0.5 each, as in section 4.2), outputs 15 deg and 3 N
#   (tuned by hand in simulation over a few variants; README gives the figures);
# - the square's geometry: a 10 m square at 5 m altitude, slow waypoints at the corners,
#   fast waypoints at the side midpoints (Figure 51 is not in the text);
# - the family: Ixx, Iyy, Izz scaled together and km, 6 points each over +-25 % (36 cases).
qft_flight: 1
name: quadrotor, ardupilot cascade (qft design) + fuzzy position
design: pitch_ardupilot.yaml
export: {rate_hz: 400, method: tustin}
vehicle:
  mass_kg: 1.26
  arm_length_m: 0.26
  kT: 1.5e-6
  kQ: 2.5e-8
  Ixx: 12.3e-3
  Iyy: 12.3e-3
  Izz: 23.0e-3
  km: 0.1
  max_motor_speed_rad_s: 2030
  frame: x               # the X frame the ardupilot design was made for (specs/pitch_ardupilot.yaml)
family: {inertia_points: 6, km_points: 6, spread: 0.25}
fuzzy:
  x: {error_step_m: 3.0, rate_step_m_s: 1.0, output_step_deg: 15.0}
  y: {error_step_m: 3.0, rate_step_m_s: 1.0, output_step_deg: 15.0}
  z: {error_step_m: 1.0, rate_step_m_s: 1.0, output_step_n: 3.0}
baseline:
  # ArduCopter's default attitude gains (normalized output; scaled by the full-scale torque)
  attitude: {ATC_ANG_PIT_P: 4.5, ATC_RAT_PIT_P: 0.135, ATC_RAT_PIT_I: 0.135, ATC_RAT_PIT_D: 0.0036,
             ATC_RAT_PIT_FLTD: 20.0}
  # ArduCopter-style position and velocity loops (PSC_POSXY_P 1, PSC_VELXY_P 2; altitude 1 and 5)
  position: {pos_p: 1.0, vel_p: 2.0, z_pos_p: 1.0, z_vel_p: 5.0}
scenarios:
  step: {amplitudes_deg: [5, 15, 25], t_step_s: 0.5, duration_s: 3.5}
  disturbance: {duration_s: 6.0, release_s: 2.0, altitude_m: 5.0}
  square: {side_m: 10.0, speed_m_s: 2.5, reach_m: 0.3, altitude_m: 5.0, duration_s: 45.0}
  # optional wind on the square flight (world-frame force, N): a constant plus a (1 - cos) gust
  # wind: {constant_n: [0.5, 0.0, 0.0], gust_n: [0.0, 2.0, 0.0], gust_start_s: 20.0, gust_duration_s: 3.0}
