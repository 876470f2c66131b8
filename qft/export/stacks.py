"""Flight-stack parameter mapping: the PIDD^2 factorized into angle P x rate PID, documented ranges."""

from __future__ import annotations

import math

import numpy as np

from ..cascade import Cascade
from ..errors import ExportError

__all__ = ["Cascade", "pidd2_cascade", "stack_parameters", "ARDUPILOT_RANGES", "PX4_RANGES"]

#: Documented parameter ranges (ArduPilot AC_AttitudeControl_Multi, PX4
#: mc_rate_control / mc_att_control parameter definitions).
ARDUPILOT_RANGES = {"ANG_P": (3.0, 12.0), "RAT_P": (0.01, 0.5), "RAT_I": (0.01, 2.0), "RAT_D": (0.0, 0.05),
                    "RAT_FLTD": (5.0, 100.0), "RAT_FLTT": (5.0, 100.0), "RAT_IMAX": (0.0, 1.0),
                    "RAT_FF": (0.0, 0.5)}
PX4_RANGES = {"ANG_P": (0.0, 12.0), "RATE_P_PITCH": (0.01, 0.6), "RATE_P_ROLL": (0.01, 0.5),
              "RATE_I": (0.0, math.inf), "RATE_D": (0.0, math.inf), "RATE_K": (0.01, 5.0),
              "RATE_FF": (0.0, math.inf)}


def _pidd2_coefficients(expr):
    r = expr.rational()
    num, den = np.trim_zeros(r.num, "f"), np.trim_zeros(r.den, "f")
    if r.delay or den.size != 2 or den[1] != 0 or num.size not in (3, 4):
        raise ExportError(f"{expr} is not a PIDD^2 or PID (c2 s^2 + c1 s + c0 + ci/s): no angle-P x rate-PID "
                          "structure to map onto the flight stack")
    num = num / den[0]
    return np.r_[np.zeros(4 - num.size), num]          # k2, k1, k0, ki


def pidd2_cascade(expr, d_on="error"):
    """All exact factorizations of a PIDD^2 ``k2 s^2 + k1 s + k0 + ki/s`` into angle P x rate PID.

    ``d_on="error"`` (ArduPilot: D on the rate error): the feedback controller
    is ``(s + Ka)(Kd s^2 + Kp s + Ki)/s``, so ``-Ka`` must be a real negative
    root of the numerator.  ``d_on="measurement"`` (PX4: D on the measured
    rate): it is ``(s + Ka)(Kp + Ki/s) + Kd s^2``, so ``Kd = k2``, ``Kp = k1``,
    ``Ki = ki/Ka`` and ``k1 Ka^2 - k0 Ka + ki = 0``.
    Returns the :class:`Cascade` list, largest ``Ka`` first; raises
    :class:`ExportError` when there is none.
    """
    k2, k1, k0, ki = _pidd2_coefficients(expr)
    out = []
    if d_on == "error":
        roots = np.roots([k2, k1, k0, ki] if k2 else [k1, k0, ki])
        cands = sorted((-x.real for x in roots if abs(x.imag) <= 1e-9 * max(1.0, abs(x)) and x.real < 0),
                       reverse=True)
        if not cands:
            raise ExportError(f"the numerator of {expr} has no real negative root: it does not factor into "
                              f"angle P times a rate PID (roots {np.round(roots, 6).tolist()})")
        for ka in cands:
            q, _ = np.polydiv([k2, k1, k0, ki], [1.0, ka])
            q = np.r_[np.zeros(3 - q.size), q]
            out.append(Cascade(float(ka), float(q[1]), float(q[2]), float(q[0])))
        return out
    disc = k0 * k0 - 4.0 * k1 * ki
    if k1 <= 0 or disc < 0:
        raise ExportError(f"{expr} has no factorization (s + Ka)(Kp + Ki/s) + Kd s^2 with real Ka > 0 "
                          f"(k1 Ka^2 - k0 Ka + ki = 0 has discriminant {disc:.6g})")
    for ka in sorted({(k0 + math.sqrt(disc)) / (2 * k1), (k0 - math.sqrt(disc)) / (2 * k1)}, reverse=True):
        if ka > 0:
            out.append(Cascade(float(ka), float(k1), float(ki / ka), float(k2)))
    if not out:
        raise ExportError(f"{expr}: no positive angle gain Ka for a D-on-measurement cascade")
    return out


def _in_range(name, value, lo, hi):
    if not lo <= value <= hi:
        return f"{name} = {value:.6g} outside its documented range [{lo:g}, {hi:g}]"
    return None


def stack_parameters(problem, design, stack, fs_hz):
    """Parameter values for ``stack`` (``ardupilot`` or ``px4``) or :class:`ExportError`.

    Tries every exact factorization and keeps the first whose values all lie
    in the documented ranges.
    """
    if problem.vehicle is None:
        raise ExportError(f"target {stack}: the spec has no vehicle block (frame, arm_length_m, kT, "
                          "max_motor_speed_rad_s or max_thrust_n) to normalize the torque command")
    v = problem.vehicle
    if design.realization is None or design.realization.rolloff == "none":
        raise ExportError(f"target {stack}: the spec has no realization roll-off; its frequency sets the "
                          "firmware's D-term filter")
    fd_hz = design.realization.wf_rad_s / (2 * math.pi)
    ax = "PIT" if v.axis == "pitch" else "RLL"
    px = "PITCH" if v.axis == "pitch" else "ROLL"
    reasons = []
    for cas in pidd2_cascade(design.controller, "error" if stack == "ardupilot" else "measurement"):
        n = cas.normalized(v.torque_full_scale_nm)
        if stack == "ardupilot":
            params = [(f"ATC_ANG_{ax}_P", n["Ka"], ARDUPILOT_RANGES["ANG_P"]),
                      (f"ATC_RAT_{ax}_P", n["Kp"], ARDUPILOT_RANGES["RAT_P"]),
                      (f"ATC_RAT_{ax}_I", n["Ki"], ARDUPILOT_RANGES["RAT_I"]),
                      (f"ATC_RAT_{ax}_D", n["Kd"], ARDUPILOT_RANGES["RAT_D"]),
                      (f"ATC_RAT_{ax}_FLTD", fd_hz, ARDUPILOT_RANGES["RAT_FLTD"]),
                      (f"ATC_RAT_{ax}_FLTT", fd_hz, ARDUPILOT_RANGES["RAT_FLTT"]),
                      (f"ATC_RAT_{ax}_FF", 0.0, ARDUPILOT_RANGES["RAT_FF"]),
                      (f"ATC_RAT_{ax}_IMAX", v.imax, ARDUPILOT_RANGES["RAT_IMAX"])]
        else:
            params = [(f"MC_{px}_P", n["Ka"], PX4_RANGES["ANG_P"]),
                      (f"MC_{px}RATE_P", n["Kp"], PX4_RANGES["RATE_P_" + px]),
                      (f"MC_{px}RATE_I", n["Ki"], PX4_RANGES["RATE_I"]),
                      (f"MC_{px}RATE_D", n["Kd"], PX4_RANGES["RATE_D"]),
                      (f"MC_{px}RATE_K", 1.0, PX4_RANGES["RATE_K"]),
                      (f"MC_{px}RATE_FF", 0.0, PX4_RANGES["RATE_FF"])]
        bad = [m for m in (_in_range(name, val, *rng) for name, val, rng in params) if m]
        if not bad:
            return cas, [(name, val) for name, val, _ in params], fd_hz
        reasons.append(f"Ka = {cas.Ka:.6g}: " + "; ".join(bad))
    raise ExportError(f"target {stack}: no factorization of {design.controller} fits the documented "
                      "parameter ranges (" + " | ".join(reasons) + ")")
