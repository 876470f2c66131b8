"""PX4's multicopter attitude loop (v1.14.x) as a :class:`qft.stack.firmware.FirmwareLoop`.

Every element cites the file it models (commits in ``docs/flight_stacks.md``):

- gyro (src/modules/sensors/vehicle_angular_velocity/VehicleAngularVelocity.cpp):
  every raw FIFO sample through ``math::LowPassFilter2p`` at IMU_GYRO_CUTOFF
  (40 Hz; the notches IMU_GYRO_NF0/NF1 and the dynamic notches off by default);
  the angular acceleration is the backward difference of the *filtered* rate at
  the raw rate, then a first-order ``AlphaFilter`` at IMU_DGYRO_CUTOFF (20 Hz);
  published (decimated, the latest sample) at IMU_GYRO_RATEMAX (400 Hz);
- rate controller (src/lib/rate_control/rate_control.cpp, mc_rate_control) on
  every publication: ``torque = K P e + I - K D a_f + FF rate_sp``, the integral
  updated *after* the output (``K I dt z^-1/(1 - z^-1)``); MC_*RATE_K multiplies
  P, I and D, not FF;
- attitude controller (src/modules/mc_att_control/AttitudeControl/AttitudeControl.cpp):
  ``rate_sp = MC_PITCH_P (theta_sp - theta)`` (small-angle form of the
  quaternion error), no roll/pitch feed-forward, no input shaping: the setpoint
  gets neither D nor the angle-P zero; it is taken to run at the rate loop's
  rate and one loop ahead (EKF2's attitude rate was not verified);
- allocation (src/modules/control_allocator/ControlAllocation/ControlAllocationPseudoInverse.cpp):
  the pseudo-inverse with roll and pitch columns normalized by
  ``sqrt(max |col|^2 / (n/2))``: a unit pitch torque command is ``2 T_max l``
  for both the X and the plus quad; THR_MDL_FAC = 0 (thrust linear in the command).

Not modelled: the integrator limit MC_PR_INT_LIM and its error-dependent
gain reduction, the rate limits MC_*RATE_MAX, saturation, the EKF (the angle
is exact), compute and output latency.  The raw gyro rate is the IMU
driver's FIFO rate (hardware-specific): ``imu_raw_rate_hz`` in the spec, 1 kHz
by default.
"""

from __future__ import annotations

from .filters import gain, integrator, lowpass1p, lowpass2p, parallel, unit_delay
from .firmware import FirmwareLoop, GyroPath, RateController
from .params import Param
from .thrust import motors_gain

__all__ = ["RELEASE", "PARAMS", "DESIGNED", "build_loop", "torque_per_unit_nm"]

RELEASE = "PX4 v1.14.x (sources read at the commits listed in docs/flight_stacks.md)"
_RC = "src/modules/mc_rate_control/mc_rate_control_params.c"
_IMU = "src/modules/sensors/vehicle_angular_velocity/imu_gyro_parameters.yaml"

PARAMS: tuple[Param, ...] = (
    Param("MC_{P}_P", 6.5, 0.0, 12.0, "1/s", "src/modules/mc_att_control/mc_att_control_params.c", "angle P",
          designable=True),
    Param("MC_{P}RATE_P", 0.15, 0.01, 0.6, "", _RC, "rate P (times K)", designable=True),
    Param("MC_{P}RATE_I", 0.2, 0.0, 1e9, "", _RC, "rate I (times K; updated after the output)", designable=True),
    Param("MC_{P}RATE_D", 0.003, 0.0, 1e9, "", _RC, "rate D on the measured acceleration (times K)",
          designable=True),
    Param("MC_{P}RATE_FF", 0.0, 0.0, 1e9, "", _RC, "rate feed-forward on the setpoint"),
    Param("MC_{P}RATE_K", 1.0, 0.01, 5.0, "", _RC, "overall rate-controller gain on P, I and D"),
    Param("MC_{PR}_INT_LIM", 0.3, 0.0, 1e9, "", _RC, "integrator limit (not active in the linear model)"),
    Param("IMU_GYRO_CUTOFF", 40.0, 0.0, 1000.0, "Hz", _IMU, "gyro low-pass (2 poles) at the raw rate; 0 = off"),
    Param("IMU_DGYRO_CUTOFF", 20.0, 0.0, 1000.0, "Hz", _IMU, "angular-acceleration low-pass (1 pole); 0 = off"),
    Param("IMU_GYRO_RATEMAX", 400.0, 100.0, 2000.0, "Hz", _IMU, "gyro publication and rate-loop rate",
          values=(100.0, 250.0, 400.0, 800.0, 1000.0, 2000.0)),
    Param("IMU_GYRO_NF0_FRQ", 0.0, 0.0, 0.0, "Hz", _IMU, "static notch (not modelled: must stay 0)", values=(0.0,)),
    Param("THR_MDL_FAC", 0.0, 0.0, 0.0, "", "src/modules/control_allocator/module.yaml",
          "thrust model (the linear model needs 0)", values=(0.0,)),
)

DESIGNED = ("MC_{P}_P", "MC_{P}RATE_P", "MC_{P}RATE_I", "MC_{P}RATE_D")


def torque_per_unit_nm(frame: str, max_thrust_n: float, arm_length_m: float) -> float:
    """N m per unit pitch/roll torque command: ``2 T_max l`` for the X and the plus quad (normalize_rpy)."""
    del frame                      # both quad frames give the same figure
    return 2.0 * max_thrust_n * arm_length_m


def build_loop(values: dict, axis: str, frame: str, max_thrust_n: float, arm_length_m: float,
               prefilter=None, imu_raw_rate_hz: float = 1000.0,
               motors: tuple[float, float | None] | None = None) -> FirmwareLoop:
    """The PX4 loop for complete parameter ``values`` (names for ``axis``).

    Example
    -------
    >>> from qft.stack.params import validate
    >>> loop = build_loop(validate(PARAMS, "pitch", {}, "stack.parameters"), "pitch", "x", 6.18, 0.26)
    >>> loop.kind, round(1 / loop.dt), round(loop.torque_per_unit_nm, 4)
    ('px4 firmware', 400, 3.2136)
    """
    p = "PITCH" if axis == "pitch" else "ROLL"
    v = {k: float(x) for k, x in values.items()}
    fs = v["IMU_GYRO_RATEMAX"]
    dt = 1.0 / fs
    k = v[f"MC_{p}RATE_K"]
    kp, ki, kd, ff = (v[f"MC_{p}RATE_{n}"] for n in ("P", "I", "D", "FF"))
    error_path = parallel(gain(k * kp, dt), integrator(k * ki, fs, delayed=True), label="K (P + I)")
    target = unit_delay(dt, "attitude controller one loop earlier")
    gyro = GyroPath(1.0 / imu_raw_rate_hz,
                    (lowpass2p(v["IMU_GYRO_CUTOFF"], imu_raw_rate_hz, "IMU_GYRO_CUTOFF"),),
                    (lowpass1p(v["IMU_DGYRO_CUTOFF"], imu_raw_rate_hz, "IMU_DGYRO_CUTOFF"),))
    ka = v[f"MC_{p}_P"]
    g, thrust_text = motors_gain(v.get("THR_MDL_FAC", 0.0), motors, "THR_MDL_FAC")
    return FirmwareLoop("px4", gyro, RateController(dt, ka, gain(ka, dt), target, error_path, ff=ff, accel=-k * kd),
                        g * torque_per_unit_nm(frame, max_thrust_n, arm_length_m), 0, prefilter,
                        dict(v, imu_raw_rate_hz=imu_raw_rate_hz),
                        (RELEASE, "attitude loop at the rate-loop rate, one loop ahead (EKF2 rate not verified)",
                         "attitude estimate exact; compute and output latency not modelled", thrust_text))
