"""Flight-stack parameter mapping: the PIDD^2 factorized into angle P x rate PID, documented ranges."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..cascade import Cascade
from ..errors import ExportError

if TYPE_CHECKING:
    from ..expr import Expression
    from ..loop import Design
    from ..spec import Problem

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


def pidd2_cascade(expr: Expression, d_on: str = "error") -> list[Cascade]:
    """All exact factorizations of a PIDD^2 ``k2 s^2 + k1 s + k0 + ki/s`` into angle P x rate PID.

    ``d_on="error"`` (ArduPilot: D on the rate error): the feedback controller
    is ``(s + Ka)(Kd s^2 + Kp s + Ki)/s``, so ``-Ka`` must be a real negative
    root of the numerator.  ``d_on="measurement"`` (PX4: D on the measured
    rate): it is ``(s + Ka)(Kp + Ki/s) + Kd s^2``, so ``Kd = k2``, ``Kp = k1``,
    ``Ki = ki/Ka`` and ``k1 Ka^2 - k0 Ka + ki = 0``.
    Returns the :class:`Cascade` list, largest ``Ka`` first; raises
    :class:`ExportError` when there is none.

    Parameters
    ----------
    expr : qft.expr.Expression
        The feedback controller, torque (N m) per rad of angle error: a
        PIDD^2 or PID (``k2`` may be 0), no dead time.
    d_on : str
        ``"error"`` (ArduPilot) or ``"measurement"`` (PX4); any other value
        is taken as ``"measurement"``.

    Returns
    -------
    list of qft.cascade.Cascade
        Every exact factorization with a real ``Ka > 0`` (1/s), largest
        ``Ka`` first; rate gains in torque units (N m per rad/s, per rad,
        per rad/s^2).

    Raises
    ------
    qft.errors.ExportError
        When ``expr`` is not a PIDD^2 or PID, or does not factor.

    Example
    -------
    ``s + 3 + 2/s = (s + Ka)(Kp s + Ki)/s`` with ``Ka = 2, Kp = 1, Ki = 1`` or
    ``Ka = 1, Kp = 1, Ki = 2`` (both roots of ``s^2 + 3 s + 2``); with D on
    the measurement, ``Ka^2 - 3 Ka + 2 = 0`` gives the same pairs:

    >>> from qft.expr import Expression
    >>> pidd2_cascade(Expression.parse("s + 3 + 2/s"))
    [Cascade(Ka=2.0, Kp=1.0, Ki=1.0, Kd=0.0), Cascade(Ka=1.0, Kp=1.0, Ki=2.0, Kd=0.0)]
    >>> pidd2_cascade(Expression.parse("s + 3 + 2/s"), "measurement")
    [Cascade(Ka=2.0, Kp=1.0, Ki=1.0, Kd=0.0), Cascade(Ka=1.0, Kp=1.0, Ki=2.0, Kd=0.0)]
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


def stack_parameters(problem: Problem, design: Design, stack: str,
                     fs_hz: float) -> tuple[Cascade, list[tuple[str, float]], float]:
    """Parameter values for ``stack`` (``ardupilot`` or ``px4``) or :class:`ExportError`.

    Tries every exact factorization and keeps the first whose values all lie
    in the documented ranges.

    Parameters
    ----------
    problem : qft.spec.Problem
        Must have a vehicle block (its full-scale torque normalizes the gains).
    design : qft.loop.Design
        Its controller (a PIDD^2) and realization roll-off (whose frequency
        sets the D-term filter).
    stack : str
        ``"ardupilot"`` (D on the error) or ``"px4"`` (D on the measurement).
    fs_hz : float
        Loop rate in Hz (not used by the mapping itself).

    Returns
    -------
    cascade : qft.cascade.Cascade
        The chosen factorization, gains in torque units.
    params : list of (str, float)
        Parameter names and values as the stack stores them (gains divided
        by the full-scale torque; filter frequencies in Hz).
    fd_hz : float
        D-term filter cutoff in Hz: ``wf_rad_s / (2 pi)`` of the roll-off.

    Raises
    ------
    qft.errors.ExportError
        Without a vehicle block or a roll-off, or when no factorization fits
        the documented ranges.

    Example
    -------
    >>> import qft
    >>> problem, design = qft.load("specs/pitch_handshaped.yaml")
    >>> cas, params, fd_hz = stack_parameters(problem, design, "ardupilot", 400.0)
    >>> params[0][0], round(params[0][1], 6), round(fd_hz, 3)      # 300 rad/s roll-off
    ('ATC_ANG_PIT_P', 6.0, 47.746)
    """
    if problem.vehicle is None:
        raise ExportError(f"target {stack}: the spec has no vehicle block (frame, arm_length_m, kT, "
                          "max_motor_speed_rad_s or max_thrust_n) to normalize the torque command")
    v = problem.vehicle
    if design.realization is None or design.realization.rolloff == "none":
        raise ExportError(f"target {stack}: the spec has no realization roll-off; its frequency sets the "
                          "firmware's D-term filter")
    # a roll-off other than "none" always has its frequency (the spec parser requires wf_rad_s)
    fd_hz = design.realization.wf_rad_s / (2 * math.pi)  # type: ignore[operator]
    ax = "PIT" if v.axis == "pitch" else "RLL"
    px = "PITCH" if v.axis == "pitch" else "ROLL"
    reasons = []
    # run_export has refused a design without a controller before calling this
    for cas in pidd2_cascade(design.controller, "error" if stack == "ardupilot" else "measurement"):  # type: ignore[arg-type]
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
