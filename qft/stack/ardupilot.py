"""ArduCopter's attitude loop (Copter-4.5.x) as a :class:`qft.stack.firmware.FirmwareLoop`.

Every element cites the file it models (commits in ``docs/flight_stacks.md``):

- gyro: ``LowPassFilter2p`` at INS_GYRO_FILTER (Copter default 20 Hz) applied to
  every raw sample at the backend rate (1 kHz, or INS_GYRO_RATE's 2/4/8 kHz),
  harmonic notch off (INS_HNTCH_ENABLE = 0); the loop reads the latest
  filtered sample (libraries/AP_InertialSensor/AP_InertialSensor_Backend.cpp,
  libraries/Filter/LowPassFilter2p.cpp);
- loop: SCHED_LOOP_RATE (400 Hz); per loop: read IMU, rate controller, motor
  output, EKF, attitude controller (ArduCopter/Copter.cpp), so the rate
  controller's output leaves in the same loop (no whole sample of delay) and
  the rate target it uses was computed one loop earlier;
- angle P: ``sqrt_controller`` in its linear region, ``w_fb = ANG_P (theta_t - theta)``
  (|error| <= 0.474 rad with the default ATC_ACCEL_P_MAX; libraries/AP_Math/control.cpp);
- setpoint path: ATC_RATE_FF_ENAB = 1 (default) shapes the target with
  ATC_INPUT_TC: ``w_t[k] = (theta_d - theta_t[k])/tc``, ``theta_t[k+1] = theta_t[k] + w_t[k] dt``,
  rate command ``ANG_P (theta_t - theta) + w_t``; with 0, ``ANG_P (theta_d - theta)``
  (libraries/AC_AttitudeControl/AC_AttitudeControl.cpp);
- AC_PID ``update_all`` (libraries/AC_PID/AC_PID.cpp): FLTT on the target,
  FLTE on the error, D on the derivative of the filtered *error* with FLTD,
  the integrator updated before the output (``Ki dt/(1 - z^-1)``), output
  ``P + I + D``; FF ``ATC_RAT_FF x`` the filtered target added by the mixer;
- mixer: ``normalise_rpy_factors`` scales the pitch (roll) factors to 0.5, so
  a unit command is ``sqrt(2) T_max l`` (X) or ``T_max l`` (plus) of torque
  (libraries/AP_Motors/AP_MotorsMatrix.cpp); thrust linear in the command once
  MOT_THST_EXPO inverts the motors' curve, battery compensation off
  (MOT_BAT_VOLT_MAX = 0) (AP_Motors_Thrust_Linearization.cpp).

In the flight simulation only (the frequency-domain analyses are linear):
the integrator clamped at IMAX and frozen while the mixer's limit flag of the
previous output is set (``AC_PID::update_i``; :class:`qft.stack.firmware.Windup`),
ArduCopter's mixer, attitude before throttle (:mod:`qft.flight.mixer`), and the
input shaping and angle P as square-root laws with ATC_ACCEL_x_MAX
(:class:`qft.stack.firmware.Shaping`; not the Euler-axis conversion of the limits).

Not modelled in the linear model (state where it holds): the sqrt_controller and
input-shaping acceleration limits (linear for errors below 0.47 rad, shaper
errors below 0.43 rad, and set-point steps below 0.0072 rad: the rate
target's slew limit ATC_ACCEL_P_MAX dt is 0.048 rad/s a tick at 400 Hz).
Not modelled at all: SMAX slew limiting (off by default), PDMX,
the EKF (the angle is taken as exact), compute and ESC latency.
"""

from __future__ import annotations

import math

from .filters import Filter, difference, gain, integrator, lowpass1p, lowpass2p, parallel, series, unit_delay
from .firmware import FirmwareLoop, GyroPath, RateController, Shaping, Windup
from .params import Param
from .thrust import motors_gain

__all__ = ["RELEASE", "PARAMS", "DESIGNED", "build_loop", "torque_per_unit_nm"]

RELEASE = "ArduCopter Copter-4.5.x (sources read at the commits listed in docs/flight_stacks.md)"
_AC = "libraries/AC_AttitudeControl/AC_AttitudeControl_Multi.cpp"
_PID = "libraries/AC_PID/AC_PID.cpp"
_ATC = "libraries/AC_AttitudeControl/AC_AttitudeControl.cpp"
_INS = "libraries/AP_InertialSensor/AP_InertialSensor.cpp"

#: The parameters the model depends on, for one axis (``{A}`` = PIT or RLL).
PARAMS: tuple[Param, ...] = (
    Param("ATC_ANG_{A}_P", 4.5, 3.0, 12.0, "1/s", _ATC, "angle P (sqrt_controller, linear region)", designable=True),
    Param("ATC_RAT_{A}_P", 0.135, 0.01, 0.5, "s/rad", _AC, "rate P", designable=True),
    Param("ATC_RAT_{A}_I", 0.135, 0.01, 2.0, "1/rad", _AC, "rate I", designable=True),
    Param("ATC_RAT_{A}_D", 0.0036, 0.0, 0.05, "s^2/rad", _AC, "rate D (on the filtered error)", designable=True),
    Param("ATC_RAT_{A}_FF", 0.0, 0.0, 0.5, "s/rad", _AC, "rate feed-forward on the filtered target"),
    Param("ATC_RAT_{A}_IMAX", 0.5, 0.0, 1.0, "", _AC, "integrator limit (flight simulation; not in the linear model)"),
    Param("ATC_RAT_{A}_FLTT", 20.0, 5.0, 100.0, "Hz", _AC, "rate-target low-pass (1 pole)"),
    Param("ATC_RAT_{A}_FLTE", 0.0, 0.0, 100.0, "Hz", _AC, "rate-error low-pass (1 pole; 0 = off)"),
    Param("ATC_RAT_{A}_FLTD", 20.0, 5.0, 100.0, "Hz", _AC, "D-term low-pass (1 pole)"),
    Param("ATC_RAT_{A}_SMAX", 0.0, 0.0, 200.0, "", _AC, "slew limiter (0 = off; the linear model needs 0)",
          values=(0.0,)),
    Param("ATC_RATE_FF_ENAB", 1.0, 0.0, 1.0, "", _ATC, "rate feed-forward and input shaping", values=(0.0, 1.0)),
    Param("ATC_ACCEL_{A1}_MAX", 110000.0, 0.0, 180000.0, "cdeg/s^2", _ATC,
          "acceleration limit of input shaping and the angle P (flight simulation; 0 = off)"),
    Param("ATC_INPUT_TC", 0.15, 0.0, 1.0, "s", _ATC, "input-shaping time constant (the setpoint prefilter)",
          designable=True),
    Param("INS_GYRO_FILTER", 20.0, 0.0, 256.0, "Hz", _INS, "gyro low-pass (2 poles) at the raw rate; 0 = off"),
    Param("INS_GYRO_RATE", 0.0, 0.0, 3.0, "", _INS, "raw gyro rate 0:1 kHz 1:2 kHz 2:4 kHz 3:8 kHz",
          values=(0.0, 1.0, 2.0, 3.0)),
    Param("INS_HNTCH_ENABLE", 0.0, 0.0, 1.0, "", "libraries/Filter/HarmonicNotchFilter.cpp",
          "harmonic notch (not modelled: must stay 0)", values=(0.0,)),
    Param("SCHED_LOOP_RATE", 400.0, 50.0, 400.0, "Hz", "libraries/AP_Scheduler/AP_Scheduler.cpp",
          "main loop rate (rate and attitude controllers)"),
    Param("MOT_BAT_VOLT_MAX", 0.0, 0.0, 0.0, "V", "libraries/AP_Motors/AP_Motors_Thrust_Linearization.cpp",
          "battery compensation off (the model's thrust scale)", values=(0.0,)),
    Param("MOT_THST_EXPO", 0.65, -1.0, 1.0, "", "libraries/AP_Motors/AP_Motors_Thrust_Linearization.cpp",
          "thrust curve the output inverts (the loop gain at hover against the motors' own curve)"),
)

#: The gains the automatic design chooses (the rest stay at the values above or the spec's).
DESIGNED = ("ATC_ANG_{A}_P", "ATC_RAT_{A}_P", "ATC_RAT_{A}_I", "ATC_RAT_{A}_D")


def torque_per_unit_nm(frame: str, max_thrust_n: float, arm_length_m: float) -> float:
    """N m of pitch/roll torque per unit rate-controller output (``normalise_rpy_factors``: factors 0.5)."""
    if frame == "x":
        return math.sqrt(2.0) * max_thrust_n * arm_length_m          # 4 motors x 0.5 T_max x l/sqrt(2)
    return max_thrust_n * arm_length_m                                # 2 motors x 0.5 T_max x l


def build_loop(values: dict, axis: str, frame: str, max_thrust_n: float, arm_length_m: float,
               prefilter=None, motors: tuple[float, float | None] | None = None) -> FirmwareLoop:
    """The ArduCopter loop for complete parameter ``values`` (names for ``axis``, as :func:`params.validate` gives).

    Example
    -------
    The shipped defaults on the thesis pitch plant (X frame, 6.2 N per motor, 0.26 m):

    >>> from qft.stack.params import validate
    >>> loop = build_loop(validate(PARAMS, "pitch", {}, "stack.parameters"), "pitch", "x", 6.18, 0.26)
    >>> loop.kind, round(1 / loop.dt), round(1 / loop.gyro.dt)
    ('ardupilot firmware', 400, 1000)
    """
    a = "PIT" if axis == "pitch" else "RLL"
    v = {k: float(x) for k, x in values.items()}
    fs = v["SCHED_LOOP_RATE"]
    dt = 1.0 / fs
    fs_raw = 1000.0 * 2 ** int(v["INS_GYRO_RATE"])
    kp, ki, kd, ff = (v[f"ATC_RAT_{a}_{n}"] for n in ("P", "I", "D", "FF"))
    ka = v[f"ATC_ANG_{a}_P"]
    # AC_PID on the error: (Kp + Ki dt/(1 - z^-1) + Kd LPF_D (1 - z^-1)/dt) LPF_E
    pid = parallel(gain(kp, dt), integrator(ki, fs), series(gain(kd, dt), difference(fs),
                                                            lowpass1p(v[f"ATC_RAT_{a}_FLTD"], fs, "FLTD")))
    flte = lowpass1p(v[f"ATC_RAT_{a}_FLTE"], fs, "FLTE")
    error_path = series(pid, flte, label="AC_PID P+I+D")
    # in flight the integrator is AC_PID::update_i's: clamped at IMAX, frozen while the mixer limits
    windup = Windup(flte, parallel(gain(kp, dt), series(gain(kd, dt), difference(fs),
                                                        lowpass1p(v[f"ATC_RAT_{a}_FLTD"], fs, "FLTD"))),
                    ki, v[f"ATC_RAT_{a}_IMAX"])
    # the rate command reaches the PID one loop late (the attitude controller runs after the outputs)
    target = series(unit_delay(dt, "attitude controller one loop earlier"),
                    lowpass1p(v[f"ATC_RAT_{a}_FLTT"], fs, "FLTT"))
    tc = v["ATC_INPUT_TC"]
    if v["ATC_RATE_FF_ENAB"] >= 0.5 and tc > 0:
        # w_t = (theta_d - theta_t)/tc, theta_t[k+1] = theta_t[k] + w_t[k] dt; command ka theta_t + w_t
        c = dt / tc
        theta_t = Filter((0.0, c), (1.0, c - 1.0), dt, "input shaping target")
        w_t = series(gain(1.0 / tc, dt), parallel(gain(1.0, dt), series(gain(-1.0, dt), theta_t)))
        shaper = parallel(series(gain(ka, dt), theta_t), w_t, label="ATC_INPUT_TC shaping")
    else:
        shaper = gain(ka, dt)
    # in flight, the shaping and the angle P are the square-root laws with the acceleration limit
    acc = math.radians(v[f"ATC_ACCEL_{a[0]}_MAX"] / 100.0)
    ang_acc = min(max(acc / 2.0, math.radians(40.0)), math.radians(720.0)) if acc > 0 else 0.0
    shaping = Shaping(tc if v["ATC_RATE_FF_ENAB"] >= 0.5 else 0.0, acc, ka, ang_acc)
    gyro = GyroPath(1.0 / fs_raw, (lowpass2p(v["INS_GYRO_FILTER"], fs_raw, "INS_GYRO_FILTER"),))
    expo = v.get("MOT_THST_EXPO", 0.65)
    g, thrust_text = motors_gain(expo, motors, "MOT_THST_EXPO")
    return FirmwareLoop("ardupilot", gyro, RateController(dt, ka, shaper, target, error_path, ff=ff, windup=windup,
                                                                           shaping=shaping),
                        g * torque_per_unit_nm(frame, max_thrust_n, arm_length_m), 0, prefilter, dict(v),
                        (RELEASE, "angle P in the sqrt_controller's linear region (|error| <= 0.47 rad)",
                         "attitude estimate exact; compute and ESC latency not modelled", thrust_text))

