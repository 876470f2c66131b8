"""Flight-stack parameter mapping of a continuous design: the PIDD^2 factorized into angle P x rate PID."""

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

__all__ = ["Cascade", "pidd2_cascade", "stack_parameters"]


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


def stack_parameters(problem: Problem, design: Design, stack: str, fs_hz: float):
    """The stack cascade (:class:`qft.stack.spec.StackSpec`) that realizes a PIDD^2 design, or :class:`ExportError`.

    Tries every exact factorization (:func:`pidd2_cascade`) and keeps the
    first whose gains lie in the documented ranges.  Every other parameter is
    the stack's shipped default, except: the loop rate (``SCHED_LOOP_RATE`` /
    ``IMU_GYRO_RATEMAX`` = ``fs_hz``) and the D-term filter, set to the
    realization roll-off's frequency (ArduPilot ATC_RAT_*_FLTD and FLTT; PX4
    IMU_DGYRO_CUTOFF); the gyro filter stays at its default.  The loop the
    firmware then runs is :class:`qft.stack.firmware.FirmwareLoop`, which is
    what the export checks.

    Returns
    -------
    cascade : qft.cascade.Cascade
        The chosen factorization, gains in torque units.
    spec : qft.stack.spec.StackSpec
        Every parameter of the stack's loop model.
    fd_hz : float
        The D-term filter cutoff in Hz: ``wf_rad_s / (2 pi)`` of the roll-off.

    Example
    -------
    >>> import qft
    >>> problem, design = qft.load("specs/pitch_handshaped.yaml")
    >>> cas, spec, fd_hz = stack_parameters(problem, design, "ardupilot", 400.0)
    >>> round(spec.values["ATC_ANG_PIT_P"], 6), round(fd_hz, 3), spec.values["INS_GYRO_FILTER"]
    (6.0, 47.746, 20.0)
    """
    from ..errors import SpecError
    from ..stack.params import validate
    from ..stack.spec import STACKS, StackSpec

    if problem.vehicle is None:
        raise ExportError(f"target {stack}: the spec has no vehicle block (frame, arm_length_m, kT, "
                          "max_motor_speed_rad_s or max_thrust_n) to normalize the torque command")
    v = problem.vehicle
    if design.realization is None or design.realization.rolloff == "none":
        raise ExportError(f"target {stack}: the spec has no realization roll-off; its frequency sets the "
                          "firmware's D-term filter")
    # a roll-off other than "none" always has its frequency (the spec parser requires wf_rad_s)
    fd_hz = design.realization.wf_rad_s / (2 * math.pi)  # type: ignore[operator]
    module = STACKS[stack]
    from ..stack.params import resolve

    scale = module.torque_per_unit_nm(v.frame, v.max_thrust_n, v.arm_length_m)
    reasons = []
    # run_export has refused a design without a controller before calling this
    for cas in pidd2_cascade(design.controller, "error" if stack == "ardupilot" else "measurement"):  # type: ignore[arg-type]
        n = cas.normalized(scale)
        if stack == "ardupilot":
            over = {"ATC_ANG_{A}_P": n["Ka"], "ATC_RAT_{A}_P": n["Kp"], "ATC_RAT_{A}_I": n["Ki"],
                    "ATC_RAT_{A}_D": n["Kd"], "ATC_RAT_{A}_FLTD": fd_hz, "ATC_RAT_{A}_FLTT": fd_hz,
                    "SCHED_LOOP_RATE": fs_hz}
        else:
            over = {"MC_{P}_P": n["Ka"], "MC_{P}RATE_P": n["Kp"], "MC_{P}RATE_I": n["Ki"], "MC_{P}RATE_D": n["Kd"],
                    "IMU_DGYRO_CUTOFF": fd_hz, "IMU_GYRO_RATEMAX": fs_hz}
        try:
            values = validate(module.PARAMS, v.axis, {resolve(k, v.axis): x for k, x in over.items()},
                              f"target {stack}")
        except SpecError as exc:
            reasons.append(f"Ka = {cas.Ka:.6g}: " + "; ".join(exc.problems))
            continue
        return cas, StackSpec(stack, v.axis, v.frame, v.max_thrust_n, v.arm_length_m, values,
                              setpoint_prefilter=design.prefilter), fd_hz
    raise ExportError(f"target {stack}: no factorization of {design.controller} fits the documented "
                      "parameter ranges (" + " | ".join(reasons) + ")")
