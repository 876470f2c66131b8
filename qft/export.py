"""From a verified continuous design to what a flight stack runs.

- :func:`discretize`: the realized controller and the prefilter at the loop
  rate (python-control ``sample_system``), as transfer functions and
  second-order sections (scipy.signal).
- :func:`sampled_controller`: a :class:`qft.check.LoopController` for the
  sampled-data loop (discrete controller, zero-order hold, sampled plant),
  so that the exported controller is checked against every bound again.
- :func:`pidd2_cascade`: the exact factorization of a PIDD^2 into angle P
  times a rate PID, normalized to a flight stack's output with the vehicle
  block, and :func:`firmware_controller` for the loop the firmware really runs.
- Writers for the export YAML/JSON, a C header, ArduPilot ``.param`` and PX4
  QGroundControl ``.params`` files.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import os
import re
from dataclasses import dataclass

import numpy as np

from .check import LoopController, check_design, continuous_controller
from .errors import QFTError

__all__ = ["ExportError", "Discrete", "discretize", "sampled_controller", "pidd2_cascade",
           "firmware_controller", "ARDUPILOT_RANGES", "PX4_RANGES", "METHODS", "TARGETS"]

METHODS = ("tustin", "zoh", "matched")
TARGETS = ("yaml", "c", "ardupilot", "px4")
PADE_ORDER = 8

#: Documented parameter ranges (ArduPilot AC_AttitudeControl_Multi, PX4
#: mc_rate_control / mc_att_control parameter definitions).
ARDUPILOT_RANGES = {"ANG_P": (3.0, 12.0), "RAT_P": (0.01, 0.5), "RAT_I": (0.01, 2.0), "RAT_D": (0.0, 0.05),
                    "RAT_FLTD": (5.0, 100.0), "RAT_FLTT": (5.0, 100.0), "RAT_IMAX": (0.0, 1.0),
                    "RAT_FF": (0.0, 0.5)}
PX4_RANGES = {"ANG_P": (0.0, 12.0), "RATE_P_PITCH": (0.01, 0.6), "RATE_P_ROLL": (0.01, 0.5),
              "RATE_I": (0.0, math.inf), "RATE_D": (0.0, math.inf), "RATE_K": (0.01, 5.0),
              "RATE_FF": (0.0, math.inf)}


class ExportError(QFTError):
    """The design cannot be exported as asked (the message says why)."""


def _tf(rational):
    import control

    if rational.delay:
        raise ExportError("a controller or prefilter with a dead time cannot be exported")
    return control.tf(rational.num, rational.den)


@dataclass(frozen=True)
class Discrete:
    """A discrete filter: transfer function in z (descending powers) and SOS."""

    num: np.ndarray
    den: np.ndarray
    sos: np.ndarray
    dt: float

    def freqresp(self, omega):
        """Response at ``exp(j omega dt)``."""
        z = np.exp(1j * np.asarray(omega, dtype=float) * self.dt)
        return np.polyval(self.num, z) / np.polyval(self.den, z)

    def sos_freqresp(self, omega):
        from scipy.signal import sosfreqz

        return sosfreqz(self.sos, worN=np.asarray(omega, dtype=float) * self.dt)[1]

    def to_dict(self):
        return {"num_z": [float(x) for x in self.num], "den_z": [float(x) for x in self.den],
                "sos": [[float(x) for x in row] for row in self.sos],
                "sos_layout": "b0 b1 b2 a0 a1 a2 per section (scipy; y = b.x - a1 y1 - a2 y2)"}


def _sos(num, den):
    """Second-order sections of ``num(z)/den(z)``, keeping every delay.

    scipy's ``tf2sos``/``zpk2sos`` pad missing zeros at the origin, which
    silently multiplies the filter by ``z^d`` (drops a ``d``-sample delay):
    here the delay goes back in as explicit ``z^-1`` sections, and the result
    is checked against the transfer function.
    """
    from scipy.signal import zpk2sos

    num = np.trim_zeros(np.asarray(num, dtype=float), "f")
    den = np.trim_zeros(np.asarray(den, dtype=float), "f")
    delay = den.size - num.size
    if delay < 0:
        raise ExportError("the discrete controller is not causal")
    z, p = np.roots(num), np.roots(den)
    # an integrator maps to z = 1 exactly; root finding leaves it at 1 +- 1e-15
    p = np.where(np.abs(p - 1.0) < 1e-9, 1.0, p)
    k = num[0] / den[0]
    sos = zpk2sos(z, p, k) if p.size else np.array([[k, 0, 0, 1, 0, 0]])
    if delay:
        # zpk2sos added `delay` zeros at z = 0 (factors z / z); undo with z^-1 sections
        sos = np.vstack([sos, np.tile([0.0, 1.0, 0.0, 1.0, 0.0, 0.0], (delay, 1))])
    return sos


def discretize(expr, fs_hz, method="tustin", prewarp_rad_s=None):
    """The continuous controller ``expr`` at ``fs_hz`` as a :class:`Discrete`.

    ``method``: ``tustin`` (with optional ``prewarp_rad_s``), ``zoh`` or
    ``matched`` (python-control ``sample_system``).  The controller must be
    proper: add a ``realization`` roll-off to an improper PIDD^2.
    """
    import control

    if method not in METHODS:
        raise ExportError(f"--method: expected one of {', '.join(METHODS)}, got {method!r}")
    r = expr.rational()
    if r.relative_degree < 0:
        raise ExportError(f"{expr} is improper (relative degree {r.relative_degree}): "
                          "add a realization roll-off (spec key 'realization') before export")
    dt = 1.0 / float(fs_hz)
    if prewarp_rad_s is not None and method != "tustin":
        raise ExportError("--prewarp applies to the tustin method only")
    if prewarp_rad_s is not None and not 0 < prewarp_rad_s < math.pi / dt:
        raise ExportError(f"--prewarp must lie between 0 and the Nyquist frequency {math.pi / dt:.6g} rad/s")
    try:
        sysd = control.sample_system(_tf(r), dt, method, prewarp_frequency=prewarp_rad_s)
    except Exception as exc:   # python-control's matched method fails on integrators
        raise ExportError(f"python-control could not discretize {expr} with method {method!r} "
                          f"({type(exc).__name__}: {exc}); use tustin or zoh") from None
    num, den = np.asarray(sysd.num[0][0], float), np.asarray(sysd.den[0][0], float)
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise ExportError(f"python-control's {method} discretization of {expr} is not finite; use tustin or zoh")
    d = Discrete(num / den[0], den / den[0], None, dt)
    sos = _sos(d.num, d.den)
    d = Discrete(d.num, d.den, sos, dt)
    w = np.geomspace(1e-2, 0.95 * math.pi / dt, 400)
    if method == "tustin":
        # exact reference: Tustin maps z = e^{j w T} to s = j (2/T) tan(w T/2), or with a prewarp
        # frequency wp to s = j wp tan(w T/2) / tan(wp T/2)
        k = 2.0 / dt if prewarp_rad_s is None else prewarp_rad_s / math.tan(prewarp_rad_s * dt / 2)
        want = expr.freqresp(k * np.tan(w * dt / 2))
    else:
        want = d.freqresp(w)
    if not np.allclose(d.sos_freqresp(w), want, rtol=1e-6, atol=1e-12 * np.abs(want).max()):
        raise ExportError("the second-order sections do not reproduce the discretized filter to 1e-6 "
                          f"(a badly conditioned {r.den.size - 1}th-order filter?)")
    return d


class _DiscreteFilter:
    """A discrete prefilter where the checker expects an expression (frequency response only)."""

    def __init__(self, d):
        self.d = d

    def freqresp(self, omega):
        return self.d.freqresp(omega)

    def rational(self):
        from .errors import SpecError

        raise SpecError("a discrete filter has no continuous rational form")

    def __str__(self):
        return f"discrete prefilter at {1 / self.d.dt:g} Hz"


def _zoh(omega, dt):
    """Zero-order hold response (1 - e^{-j w T})/(j w T): sinc magnitude, half-sample delay."""
    x = np.asarray(omega, dtype=float) * dt
    return np.exp(-0.5j * x) * np.sinc(x / (2 * math.pi))


def _plant_ss(problem, i, with_rate=False):
    """Plant ``i`` as a state-space model; outputs ``[y]`` or ``[y, s y]`` (a dead time by Pade)."""
    import control

    r = problem.plant.rational(i)
    num, den = r.num, r.den
    if r.delay:
        pn, pd = control.pade(r.delay, PADE_ORDER)
        num, den = np.polymul(num, pn), np.polymul(den, pd)
    sys = control.ss(control.tf(num, den))
    if not with_rate:
        return sys
    if np.any(sys.D != 0):
        raise ExportError("a plant with direct feedthrough has no measurable rate output")
    # s C (sI - A)^-1 B = C B + C A (sI - A)^-1 B
    return control.ss(sys.A, sys.B, np.vstack([sys.C, sys.C @ sys.A]), np.vstack([sys.D, sys.C @ sys.B]))


def _sampled_stability(problem, dt, K, with_rate=False, label=""):
    """Closed-loop poles of the sampled-data loop for every plant.

    ``K`` is the discrete controller in state space, acting on the sampled
    angle (and, ``with_rate``, on the sampled rate: inputs ``[y, s y]``); the
    plant is discretized with a zero-order hold and the loop closed in state
    space, so that no polynomial products blur the poles at z = 1.
    """
    import control

    unstable, nominal_stable, worst = [], True, 0.0
    for i in range(problem.plant.n_plants):
        Pd = control.sample_system(_plant_ss(problem, i, with_rate=with_rate), dt, "zoh")
        poles = control.feedback(Pd, K).poles()
        mag = float(np.abs(poles).max()) if poles.size else 0.0
        worst = max(worst, mag)
        if not mag < 1.0 - 1e-9:
            unstable.append({"parameters": problem.plant.parameters_of(i), "max_pole_abs": mag})
            nominal_stable &= i != 0
    return {"passed": not unstable, "nominal_stable": nominal_stable, "unstable_plants": unstable,
            "n_plants": problem.plant.n_plants, "max_pole_real": math.log(max(worst, 1e-300)) / dt,
            "max_pole_abs": worst,
            "method": f"eigenvalues of the sampled-data loop {label}(plant by zero-order hold, |z| < 1)"}


def _ctf(d):
    import control

    return control.tf(d.num, d.den, d.dt)


def sampled_controller(d, label="discrete controller"):
    """The sampled-data loop of a :class:`Discrete` controller as a LoopController.

    Frequency response ``C(e^{j w T}) H_zoh(j w)``; stability from the poles of
    the discrete loop with the zero-order-hold plant.
    """
    return LoopController(f"{label} at {1 / d.dt:g} Hz (with zero-order hold)",
                          lambda w: d.freqresp(w) * _zoh(w, d.dt),
                          lambda problem: _sampled_stability(problem, d.dt, control_ss(_ctf(d))))


def control_ss(tf):
    import control

    return control.ss(tf)


@dataclass(frozen=True)
class Cascade:
    """Angle P ``Ka`` and rate PID gains ``Kp, Ki, Kd`` in torque units (N m per rad/s ...)."""

    Ka: float
    Kp: float
    Ki: float
    Kd: float

    def normalized(self, torque_full_scale_nm):
        t = torque_full_scale_nm
        return {"Ka": self.Ka, "Kp": self.Kp / t, "Ki": self.Ki / t, "Kd": self.Kd / t}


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


def _lpf(fc_hz, dt):
    """Discrete first-order low-pass of the firmware, alpha = dt/(dt + 1/(2 pi fc))."""
    import control

    alpha = dt / (dt + 1.0 / (2.0 * math.pi * fc_hz))
    return control.tf([alpha, 0.0], [1.0, alpha - 1.0], dt)


def firmware_controller(cascade, stack, dt, torque_full_scale_nm, d_filter_hz, target_filter_hz=None):
    """The loop the firmware runs, with its discrete I, filtered D and loop rate.

    ArduPilot (AC_PID): rate error ``e = LPF_T(Ka e_angle) - q``, output
    ``Kp e + Ki T/(1 - z^-1) e + Kd LPF_D (1 - z^-1)/T e`` (D on the rate error).
    PX4 (mc_rate_control): ``e = Ka e_angle - q``, output
    ``Kp e + Ki T z^-1/(1 - z^-1) e - Kd LPF_D (1 - z^-1)/T q`` (D on the measured rate).
    The gyro rate ``q`` is the measured ``s theta``; the output is torque
    ``torque_full_scale_nm`` times the normalized command, held by a ZOH.
    Returns a LoopController.
    """
    import control

    n = cascade.normalized(torque_full_scale_nm)
    zinv = control.tf([1.0], [1.0, 0.0], dt)
    integ = control.tf([n["Ki"] * dt, 0.0], [1.0, -1.0], dt)             # Ki T/(1 - z^-1)
    diff = control.tf([1.0, -1.0], [dt, 0.0], dt) * _lpf(d_filter_hz, dt)  # (1 - z^-1)/T LPF
    tau = torque_full_scale_nm
    total = control.ss([], [], [], [[1.0, 1.0]], dt)
    if stack == "ardupilot":
        pid = n["Kp"] + integ + n["Kd"] * diff
        target = _lpf(target_filter_hz, dt) if target_filter_hz else control.tf([1.0], [1.0], dt)
        theta_part = tau * n["Ka"] * target * pid
        rate_part = tau * pid
        # one integrator acting on the rate error: u = tau PID (Ka T theta + q)
        rate_error = total * control.append(control.ss(n["Ka"] * target), control.ss(control.tf([1.0], [1.0], dt)))
        K = tau * control.ss(pid) * rate_error
    elif stack == "px4":
        pi = n["Kp"] + integ * zinv
        theta_part = tau * n["Ka"] * pi
        rate_part = tau * (pi + n["Kd"] * diff)
        rate_error = control.ss([], [], [], [[n["Ka"], 1.0]], dt)
        only_rate = control.ss([], [], [], [[0.0, 1.0]], dt)
        K = tau * (control.ss(pi) * rate_error + control.ss(n["Kd"] * diff) * only_rate)
    else:
        raise ValueError(stack)

    def fr(omega):
        z = np.exp(1j * np.asarray(omega, dtype=float) * dt)
        return (_eval(theta_part, z) + _eval(rate_part, z) * 1j * np.asarray(omega)) * _zoh(omega, dt)

    return LoopController(f"{stack} cascade at {1 / dt:g} Hz (Ka={n['Ka']:.6g}, Kp={n['Kp']:.6g}, "
                          f"Ki={n['Ki']:.6g}, Kd={n['Kd']:.6g}, D filter {d_filter_hz:g} Hz)", fr,
                          lambda problem: _sampled_stability(problem, dt, K, with_rate=True,
                                                             label=f"with the {stack} cascade "))


def _eval(tf, z):
    num, den = np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)
    return np.polyval(num, z) / np.polyval(den, z)


def _in_range(name, value, lo, hi):
    if not lo <= value <= hi:
        return f"{name} = {value:.6g} outside its documented range [{lo:g}, {hi:g}]"
    return None


def stack_parameters(problem, stack, fs_hz):
    """Parameter values for ``stack`` (``ardupilot`` or ``px4``) or :class:`ExportError`.

    Tries every exact factorization and keeps the first whose values all lie
    in the documented ranges.
    """
    if problem.vehicle is None:
        raise ExportError(f"target {stack}: the spec has no vehicle block (frame, arm_length_m, kT, "
                          "max_motor_speed_rad_s or max_thrust_n) to normalize the torque command")
    v = problem.vehicle
    if problem.realization is None or problem.realization.rolloff == "none":
        raise ExportError(f"target {stack}: the spec has no realization roll-off; its frequency sets the "
                          "firmware's D-term filter")
    fd_hz = problem.realization.wf_rad_s / (2 * math.pi)
    ax = "PIT" if v.axis == "pitch" else "RLL"
    px = "PITCH" if v.axis == "pitch" else "ROLL"
    reasons = []
    for cas in pidd2_cascade(problem.controller, "error" if stack == "ardupilot" else "measurement"):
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
    raise ExportError(f"target {stack}: no factorization of {problem.controller} fits the documented "
                      "parameter ranges (" + " | ".join(reasons) + ")")


def _slug(text):
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_").lower() or "qft"


def _fmt(x):
    return f"{x:.9g}"


def _cf(x):
    """A C float literal (always with a decimal point or exponent)."""
    t = f"{float(x):.9g}"
    if not any(ch in t for ch in ".en"):
        t += ".0"
    return t + "f"


def export_date():
    """UTC date of the export; ``SOURCE_DATE_EPOCH`` makes it reproducible."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    when = (_dt.datetime.fromtimestamp(int(epoch), _dt.timezone.utc) if epoch and epoch.isdigit()
            else _dt.datetime.now(_dt.timezone.utc))
    return when.strftime("%Y-%m-%dT%H:%M:%SZ")


def c_header(name, title, fs_hz, controller, prefilter, torque_limit_nm, test_in, test_out, test_pf_out=None):
    """Text of a C header with the SOS of the controller (and prefilter) and a test vector."""
    up = _slug(name).upper()
    low = _slug(name)
    lines = [f"/* {title}: discrete QFT controller exported by qft. Generated file: do not edit. */",
             f"#ifndef QFT_{up}_H", f"#define QFT_{up}_H", "",
             f"#define QFT_{up}_RATE_HZ {_cf(fs_hz)}",
             "/* Controller: input pitch/roll error e = F(r) - y (rad), output torque (N m). */",
             f"#define QFT_{up}_C_STAGES {controller.sos.shape[0]}",
             f"#define QFT_{up}_C_STATE_LEN {2 * controller.sos.shape[0]}"]
    if torque_limit_nm is not None:
        lines += [f"#define QFT_{up}_U_MAX {_cf(torque_limit_nm)}",
                  f"#define QFT_{up}_U_MIN (-{_cf(torque_limit_nm)})"]
    lines.append("")

    def arrays(tag, d):
        n = d.sos.shape[0]
        out = [f"/* {tag}: {n} sections, direct form II transposed; rows b0 b1 b2 a1 a2 with",
               " * y = b0 x + s1; s1 = b1 x - a1 y + s2; s2 = b2 x - a2 y  (scipy sign convention) */",
               f"static const float qft_{low}_{tag}_sos[{n}][5] = {{"]
        for row in d.sos:
            out.append("    {" + ", ".join(_cf(row[k]) for k in (0, 1, 2, 4, 5)) + "},")
        out.append("};")
        out.append(f"/* {tag} for CMSIS-DSP arm_biquad_cascade_df2T_f32: {{b0, b1, b2, -a1, -a2}} per stage */")
        out.append(f"static const float qft_{low}_{tag}_cmsis[{5 * n}] = {{")
        for row in d.sos:
            out.append("    " + ", ".join(_cf(v) for v in (row[0], row[1], row[2], -row[4], -row[5])) + ",")
        out.append("};")
        return out

    lines += arrays("c", controller)
    if prefilter is not None:
        lines += ["", "/* Prefilter F: applied to the reference r before the error is formed. */",
                  f"#define QFT_{up}_F_STAGES {prefilter.sos.shape[0]}"]
        lines += arrays("f", prefilter)
    lines += ["", "/* Test vector: input and expected controller output (scipy sosfilt, zero initial state). */",
              f"#define QFT_{up}_TEST_LEN {len(test_in)}",
              f"static const float qft_{low}_test_in[{len(test_in)}] = {{"]
    lines += ["    " + ", ".join(_cf(x) for x in test_in[k:k + 6]) + "," for k in range(0, len(test_in), 6)]
    lines += ["};", f"static const float qft_{low}_test_out[{len(test_out)}] = {{"]
    lines += ["    " + ", ".join(_cf(x) for x in test_out[k:k + 6]) + "," for k in range(0, len(test_out), 6)]
    lines.append("};")
    if test_pf_out is not None:
        lines += [f"static const float qft_{low}_test_f_out[{len(test_pf_out)}] = {{"]
        lines += ["    " + ", ".join(_cf(x) for x in test_pf_out[k:k + 6]) + ","
                  for k in range(0, len(test_pf_out), 6)]
        lines.append("};")
    lines += ["", "/* One step of a DF2T cascade; state holds 2 floats per stage, zeroed at start. */",
              f"static inline float qft_{low}_sos_step(const float (*sos)[5], float *state, int stages, float x)",
              "{", "    for (int i = 0; i < stages; ++i) {",
              "        const float *c = sos[i];", "        float *s = state + 2 * i;",
              "        float y = c[0] * x + s[0];", "        s[0] = c[1] * x - c[3] * y + s[1];",
              "        s[1] = c[2] * x - c[4] * y;", "        x = y;", "    }", "    return x;", "}", "",
              f"#endif /* QFT_{up}_H */", ""]
    return "\n".join(lines)


def ardupilot_param_text(name, params, notes):
    lines = [f"# {name}: ArduPilot parameters exported by qft", *[f"# {n}" for n in notes]]
    lines += [f"{k},{_fmt(v)}" for k, v in params]
    return "\n".join(lines) + "\n"


def px4_params_text(name, params, notes):
    lines = [f"# Onboard parameters for Vehicle 1 ({name}, exported by qft)", *[f"# {n}" for n in notes],
             "#", "# Vehicle-Id Component-Id Name Value Type"]
    lines += [f"1\t1\t{k}\t{v:.9g}\t9" for k, v in params]
    return "\n".join(lines) + "\n"


def verification(d, expr, up_to_rad_s):
    """Largest gain (%) and phase (deg) error of ``d`` against ``expr`` up to ``up_to_rad_s``."""
    w = np.geomspace(min(1e-2, up_to_rad_s / 100), up_to_rad_s, 2000)
    hc, hd = expr.freqresp(w), d.freqresp(w)
    gain = np.abs(np.abs(hd) / np.abs(hc) - 1.0) * 100
    phase = np.degrees(np.abs(np.angle(hd / hc)))
    return {"up_to_rad_s": float(up_to_rad_s), "max_gain_error_pct": float(gain.max()),
            "max_phase_error_deg": float(phase.max()),
            "at_rad_s": {"gain": float(w[np.argmax(gain)]), "phase": float(w[np.argmax(phase)])}}


def summarize(report):
    return {"passed": report.passed, "controller": report.controller,
            "specs": {s["label"]: {"passed": s["passed"], "margin_db": s["worst"]["margin_db"],
                                   "design_margin_db": min((r["margin_db"] for r in s["design_frequencies"]
                                                            if r["margin_db"] is not None), default=None)}
                      for s in report.specs},
            "stability": {"passed": report.stability["passed"],
                          "unstable": len(report.stability["unstable_plants"])},
            "design_frequencies_passed": all(d["passed"] for d in report.design_frequencies)}


def regressions(reference, other):
    """What ``other`` fails that ``reference`` met (list of strings)."""
    out = []
    for a, b in zip(reference.specs, other.specs):
        if a["passed"] and not b["passed"]:
            out.append(f"{a['label']} (margin {a['worst']['margin_db']:+.2f} -> {b['worst']['margin_db']:+.2f} dB)")
    if reference.stability["passed"] and not other.stability["passed"]:
        out.append("closed-loop stability")
    return out


def check_continuous(problem, points):
    return check_design(problem, points, controller=continuous_controller(problem.realized_controller))


@dataclass
class ExportResult:
    """Everything ``qft export`` writes: ``files`` maps file names to text."""

    files: dict
    data: dict
    passed: bool
    lines: list


def run_export(problem, fs_hz=400.0, method="tustin", prewarp_rad_s=None, targets=("yaml", "c"),
               points=1000, spec_name=None, progress=None):
    """Discretize, verify and render every requested target (nothing is written here).

    Raises :class:`ExportError` before anything is rendered when a target
    cannot be produced.  ``passed`` is False when a sampled-data or firmware
    loop fails a spec that the continuous (realized) design met.
    """
    from . import __version__

    tick = progress or (lambda label: None)
    bad = [t for t in targets if t not in TARGETS]
    if bad:
        raise ExportError(f"--target: unknown {', '.join(bad)}; valid targets: {', '.join(TARGETS)}")
    if problem.controller is None:
        raise ExportError("controller: no controller to export")
    if not (isinstance(fs_hz, (int, float)) and fs_hz > 0):
        raise ExportError(f"--rate must be > 0 Hz, got {fs_hz!r}")
    nyquist = math.pi * fs_hz
    realized = problem.realized_controller
    name = spec_name or _slug(problem.name)
    # refuse early: every target must be producible before anything is computed at length
    stack = {t: stack_parameters(problem, t, fs_hz) for t in ("ardupilot", "px4") if t in targets}
    tick("discretize")
    dc = discretize(realized, fs_hz, method, prewarp_rad_s)
    df = discretize(problem.prefilter, fs_hz, method, prewarp_rad_s) if problem.prefilter is not None else None
    below = problem.frequencies[problem.frequencies < nyquist]
    up_to = float(below.max()) if below.size else 0.5 * nyquist
    ver = {"controller": verification(dc, realized, up_to)}
    if df is not None:
        ver["prefilter"] = verification(df, problem.prefilter, up_to)

    tick("check continuous")
    cont = check_continuous(problem, points)
    tick("check sampled-data")
    sampled = problem if df is None else dataclasses.replace(problem, prefilter=_DiscreteFilter(df))
    disc = check_design(sampled, points, controller=sampled_controller(dc))
    checks = {"continuous": summarize(cont), "sampled_data": summarize(disc)}
    failures = {"sampled_data": regressions(cont, disc)}
    lines = [f"continuous (realized) design: {'PASS' if cont.passed else 'FAIL'}",
             f"sampled-data loop at {fs_hz:g} Hz ({method}): {'PASS' if disc.passed else 'FAIL'}",
             f"  controller error up to {up_to:g} rad/s: gain {ver['controller']['max_gain_error_pct']:.3f} %, "
             f"phase {ver['controller']['max_phase_error_deg']:.3f} deg"]
    if df is not None:
        lines.append(f"  prefilter error up to {up_to:g} rad/s: gain {ver['prefilter']['max_gain_error_pct']:.3f} %, "
                     f"phase {ver['prefilter']['max_phase_error_deg']:.3f} deg")
    for s_c, s_d in zip(cont.specs, disc.specs):
        lines.append(f"  {s_c['label']:<20} margin {s_c['worst']['margin_db']:+.2f} dB continuous, "
                     f"{s_d['worst']['margin_db']:+.2f} dB sampled-data")

    v = problem.vehicle
    torque_limit = v.torque_full_scale_nm if v is not None else None
    files = {}
    fw = {}
    for t, (cas, params, fd_hz) in stack.items():
        tick(f"check {t}")
        ctrl = firmware_controller(cas, t, 1.0 / fs_hz, v.torque_full_scale_nm, fd_hz,
                                   target_filter_hz=fd_hz if t == "ardupilot" else None)
        rep = check_design(problem, points, controller=ctrl)
        fw[t] = {"parameters": dict(params), "cascade_torque_units": cas.__dict__, "check": summarize(rep)}
        failures[t] = regressions(cont, rep)
        lines.append(f"{t} cascade (firmware-equivalent, {fs_hz:g} Hz): {'PASS' if rep.passed else 'FAIL'}"
                     + "".join(f"; {s['label']} {s['worst']['margin_db']:+.2f} dB" for s in rep.specs))
        form = ("(s + Ka)(Kd s^2 + Kp s + Ki)/s" if t == "ardupilot" else "(s + Ka)(Kp + Ki/s) + Kd s^2")
        notes = [f"Design: C(s) = {problem.controller}  (torque N m per rad of {v.axis} error)",
                 f"Exact factorization C(s) = {form} with Ka = {cas.Ka:.9g} 1/s,",
                 f"  Kp = {cas.Kp:.9g}, Ki = {cas.Ki:.9g}, Kd = {cas.Kd:.9g} (N m per rad/s, per rad, per rad/s^2)",
                 f"Normalization: full-scale rate-controller output = {v.torque_full_scale_nm:.6g} N m "
                 f"({v.frame} frame, arm {v.arm_length_m:g} m, max thrust {v.max_thrust_n:.6g} N per motor,",
                 "  thrust linear in the motor command; the mixer's largest pitch/roll command drives one side",
                 "  to +T_max/2 and the other to -T_max/2 about hover). Gains below are torque gains / full scale.",
                 "Continuous gains in the stack's units: the firmware discretizes P, I and D itself.",
                 f"D-term filter {fd_hz:.6g} Hz from the realization roll-off at {problem.realization.wf_rad_s:g} rad/s.",
                 f"Loop rate assumed {fs_hz:g} Hz. The prefilter F(s) = {problem.prefilter} is not a parameter of",
                 "  this stack: apply it to the attitude setpoint (it is in the C header and the export YAML).",
                 f"Firmware-equivalent check of this cascade: {'PASS' if rep.passed else 'FAIL'}."]
        if t == "ardupilot":
            notes.insert(7, "AC_PID: D acts on the rate error, so the feedback loop equals the factorized design;"
                            " FLTT filters the rate target (set to the D filter frequency).")
            files[f"{name}.param"] = ardupilot_param_text(problem.name, params, notes)
        else:
            notes.insert(7, "mc_rate_control: D acts on the measured rate (angular acceleration), hence the"
                            " factorization above, which equals the design's feedback loop exactly."
                            f" D filter: IMU_DGYRO_CUTOFF = {fd_hz:.6g} Hz is assumed (not written).")
            files[f"{name}.params"] = px4_params_text(problem.name, params, notes)

    data = {
        "qft_export": 1,
        "provenance": {"toolkit": f"qft {__version__}",
                       "spec": os.path.basename(problem.source) if problem.source else None,
                       "spec_sha256": problem.sha256,
                       "date_utc": export_date()},
        "signals": {"controller_input": f"{v.axis if v else 'attitude'} error e = F(r) - y, rad",
                    "controller_output": "torque command, N m",
                    "sign_convention": "negative feedback: u = C e, e = F r - y; positive u raises y",
                    "prefilter": "F acts on the reference r only"},
        "sample_rate_hz": float(fs_hz), "method": method, "prewarp_rad_s": prewarp_rad_s,
        "continuous": {"controller": str(problem.controller),
                       "prefilter": None if problem.prefilter is None else str(problem.prefilter),
                       "realization": None if problem.realization is None else problem.realization.to_dict(),
                       "realized_controller": str(realized)},
        "discrete": {"controller": dc.to_dict(), "prefilter": None if df is None else df.to_dict()},
        "verification": {"frequency_response": ver, "checks": checks,
                         "firmware": {t: {"check": f["check"], "parameters": f["parameters"]} for t, f in fw.items()},
                         "regressions": failures},
        "limits": {"torque_max_nm": torque_limit,
                   "note": "full-scale torque of the vehicle block" if torque_limit else "no vehicle block"},
    }
    if "yaml" in targets:
        import json

        import yaml

        files[f"{name}.qftexport.yaml"] = yaml.safe_dump(data, sort_keys=False, width=100)
        files[f"{name}.qftexport.json"] = json.dumps(data, indent=2, allow_nan=False) + "\n"
    if "c" in targets:
        from scipy.signal import sosfilt

        rng = np.random.default_rng(20161)
        x = np.round(rng.uniform(-0.1, 0.1, 240), 6)
        files[f"{name}_qft.h"] = c_header(name, problem.name, fs_hz, dc, df, torque_limit, x, sosfilt(dc.sos, x),
                                          None if df is None else sosfilt(df.sos, x))
    passed = not any(failures.values())
    if not passed:
        lines.append("export FAILS: " + "; ".join(f"{k}: {', '.join(v)}" for k, v in failures.items() if v)
                     + " (the continuous design met these)")
    return ExportResult(files, data, passed, lines)
