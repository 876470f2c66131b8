"""ArduCopter's motor mixer in flight: attitude before throttle, and the limit flag its rate PIDs read.

``AP_MotorsMatrix::output_armed_stabilizing`` (libraries/AP_Motors/AP_MotorsMatrix.cpp, read at
commit ``0189a4b1937118d69c43b8d171f93d28b6681e8f``), for the simulation's quadrotor, in the
firmware's normalized units (thrust of each motor as a fraction of its maximum; the thrust
linearization taken as exact, as the loop model does):

1. ``roll, pitch, yaw`` commands from the torques: a unit command gives the motors a thrust
   fraction ``factor_i`` with ``max_i |factor_i| = 0.5`` (``normalise_rpy_factors``), so the
   unit torque is ``0.5 / max_i |c_i|`` with ``c_i`` the thrust fraction of motor ``i`` per N m
   (from the vehicle's own mixing matrix: ``T_max l`` for pitch on a plus frame);
   ``throttle = U1 / (4 T_max)`` (throttle factors 1);
2. ``throttle_avg_max = max(thr, thr (1 - mix) + hover mix)`` (``AC_AttitudeControl_Multi::
   get_throttle_avg_max``) with ``mix`` = ATC_THR_MIX_MAX (0.5, its default, the value the mix
   slews to in an automatic mode) and ``hover`` the vehicle's hover throttle (MOT_THST_HOVER once
   learned: ``m g / (4 T_max)``), constrained to ``[thr, 1]``;
3. yaw limited to the room left above and below ``min(0.5, throttle_avg_max) + rp_i`` on every
   motor, but at least MOT_YAW_HEADROOM (200, i.e. 0.2);
4. ``rpy_scale = 1/(high - low)`` when roll, pitch and yaw span more than the full range, and at
   most ``-throttle_avg_max/low``; then the throttle is moved to fit (``thr_adj``), roll and pitch
   first; **limit** (roll and pitch) is set when ``rpy_scale < 1``;
5. motor ``i``'s thrust ``(best + thr_adj) + rpy_scale rpyt_i``, clamped to [0, 1]
   (``thrust_to_actuator``), gives the commanded speed ``sqrt(thrust T_max / kT)``.

The limit flags are cleared at every output and set by it (``AP_MotorsMulticopter::output_logic``,
THROTTLE_UNLIMITED); the rate controller runs before the motor output in each loop
(ArduCopter/Copter.cpp), so a tick's PIDs read the previous tick's flag.

Not modelled: thrust boost / motor-loss handling (quads cannot use it), the throttle low
compensation of other modes, battery and air-density compensation (off: MOT_BAT_VOLT_MAX = 0).
"""

from __future__ import annotations

import numpy as np

__all__ = ["THR_MIX_MAX", "YAW_HEADROOM", "mixer_parameters", "ardupilot_mix", "ardupilot_mix_rows"]

#: ATC_THR_MIX_MAX default (AC_AttitudeControl_Multi.h ``AC_ATTITUDE_CONTROL_MAX_DEFAULT``).
THR_MIX_MAX = 0.5
#: MOT_YAW_HEADROOM default (``AP_MOTORS_YAW_HEADROOM_DEFAULT`` 200, times 0.001).
YAW_HEADROOM = 0.2
#: Number of per-row mixer parameters (see :func:`mixer_parameters`).
N_PARAMS = 8


def mixer_parameters(Minv: np.ndarray, kT: np.ndarray, mass: np.ndarray, omega_max: float,
                     g: float) -> tuple[np.ndarray, np.ndarray]:
    """Per row ``(params (n, 8), factors (n, 4, 3))`` of :func:`ardupilot_mix`.

    ``params``: unit roll, pitch and yaw torques (N m per unit command), T_max (N), hover throttle,
    ATC_THR_MIX_MAX, the yaw headroom, ``omega_max^2`` (thrust fraction 1). ``factors[:, i, a]``: motor
    ``i``'s thrust fraction per unit command of axis ``a`` (roll, pitch, yaw).
    """
    Minv = np.asarray(Minv, dtype=float)
    n = Minv.shape[0]
    tmax = np.asarray(kT, dtype=float) * omega_max ** 2
    c = np.asarray(kT, dtype=float)[:, None, None] * Minv[:, :, 1:4] / tmax[:, None, None]   # per N m
    unit = 0.5 / np.max(np.abs(c), axis=1)                                                    # (n, 3)
    factors = c * unit[:, None, :]
    params = np.zeros((n, N_PARAMS))
    params[:, 0:3] = unit
    params[:, 3] = tmax
    params[:, 4] = np.asarray(mass, dtype=float) * g / (4.0 * tmax)
    params[:, 5] = THR_MIX_MAX
    params[:, 6] = YAW_HEADROOM
    params[:, 7] = omega_max ** 2
    return params, factors


def ardupilot_mix(U1, U2, U3, U4, p, f, out) -> float:
    """One row: motor speeds squared into ``out`` (4,) from thrust (N) and torques (N m); returns the limit flag.

    ``p``, ``f``: the row's :func:`mixer_parameters`. Scalar code (the compiled flight kernel runs it).

    Example
    -------
    Hover with a small pitch command on a plus frame: no limit, pitch torque delivered exactly.

    >>> from qft.flight.model import G
    >>> Minv = np.linalg.inv(np.array([[1.5e-6] * 4, [0, 1.5e-6 * 0.26, 0, -1.5e-6 * 0.26],
    ...                                [-1.5e-6 * 0.26, 0, 1.5e-6 * 0.26, 0], [-2.5e-8, 2.5e-8, -2.5e-8, 2.5e-8]]))
    >>> p, f = mixer_parameters(Minv[None], np.array([1.5e-6]), np.array([1.26]), 2030.0, G)
    >>> w2 = np.zeros(4)
    >>> ardupilot_mix(1.26 * G, 0.0, 0.05, 0.0, p[0], f[0], w2)
    0.0
    >>> round(float(1.5e-6 * 0.26 * (w2[2] - w2[0])), 12)
    0.05
    """
    roll = U2 / p[0]
    pitch = U3 / p[1]
    yaw = U4 / p[2]
    thr = U1 / (4.0 * p[3])
    if thr <= 0.0:
        thr = 0.0
    if thr >= 1.0:
        thr = 1.0
    avg_max = max(thr, thr * max(0.0, 1.0 - p[5]) + p[4] * p[5])
    avg_max = min(max(avg_max, thr), 1.0)
    best = min(0.5, avg_max)
    yaw_allowed = 1.0
    for i in range(4):
        rp = roll * f[i, 0] + pitch * f[i, 1]
        yf = f[i, 2]
        if yf != 0.0:
            t_best = best + rp
            room = 1.0 - t_best if yaw * yf > 0.0 else t_best
            yaw_allowed = min(yaw_allowed, max(room, 0.0) / abs(yf))
    yaw_allowed = max(yaw_allowed, p[6])
    if abs(yaw) > yaw_allowed:
        yaw = min(max(yaw, -yaw_allowed), yaw_allowed)
    low, high = 1.0, -1.0
    for i in range(4):
        v = (roll * f[i, 0] + pitch * f[i, 1]) + yaw * f[i, 2]
        out[i] = v
        low = min(low, v)
        high = max(high, v)
    scale = 1.0
    if high - low > 1.0:
        scale = 1.0 / (high - low)
    if avg_max + low < 0.0:
        scale = min(scale, -avg_max / low)
    high *= scale
    low *= scale
    best = -low
    adj = thr - best
    limit = 0.0
    if scale < 1.0:
        limit = 1.0
        adj = 0.0
    elif adj < 0.0:
        adj = 0.0
    elif adj > 1.0 - (best + high):
        adj = 1.0 - (best + high)
    base = best + adj
    for i in range(4):
        t = base + scale * out[i]
        out[i] = min(max(t, 0.0), 1.0) * p[7]
    return limit


def ardupilot_mix_rows(U: np.ndarray, params: np.ndarray, factors: np.ndarray, rows=None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`ardupilot_mix` for ``rows`` of ``U (n, 4)``: ``(omega_d (len, 4), limit (len,) bool)``."""
    rows = np.arange(U.shape[0]) if rows is None else np.asarray(rows)
    w2 = np.zeros((rows.size, 4))
    lim = np.zeros(rows.size, dtype=bool)
    for j, r in enumerate(rows):
        lim[j] = ardupilot_mix(float(U[r, 0]), float(U[r, 1]), float(U[r, 2]), float(U[r, 3]),
                               params[r], factors[r], w2[j]) > 0.5
    return np.sqrt(w2), lim

