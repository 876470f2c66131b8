"""Time-domain validation: step responses of ``F T`` of every plant against the TL/TU steps.

Uses the realized continuous loop of a design and the plant-input
disturbance step ``P/(1+L)`` of every plant.  QFT's frequency-domain specs do
not imply the time-domain envelope; this check says whether the design also
meets it.

- Rational loops are simulated exactly at the sample instants (python-control's
  step response: zero-order-hold discretization of the closed loop, exact for a
  step).  A plant dead time is kept *exact*: :func:`simulate_delay_loop` holds the
  plant input in a buffer of whole samples (the sample time divides the delay),
  the plant and controller discretized exactly for a held input; only the
  controller's sampling of the error is an approximation (O(dt)).  No Padé.
- The window is sized from the slowest closed-loop pole (every plant, the
  prefilter and TL/TU): eight of its time constants, so that a slow tail (a
  pole-zero dipole of the prefilter) is inside it; the start is also simulated
  finely on the TL/TU time scale.  Slow dipoles are flagged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import SpecError
from .loop import Design

__all__ = ["TimeValidation", "time_validation", "ENVELOPE_TOL", "simulate_delay_loop", "simulate_delay_family",
           "slow_dipoles",
           "closed_loop_poles", "Dipole"]

#: A response counts as inside the step envelope up to this distance (of the
#: step): the simulation's own rounding.
ENVELOPE_TOL = 1e-9

#: Longest simulated window (s) and the most samples per window.
MAX_DURATION_S = 3600.0
MAX_POINTS = 10_000

#: A pole and a zero count as a dipole when they are this close relative to the pole's magnitude.
DIPOLE_REL_DISTANCE = 0.25


@dataclass(frozen=True)
class Dipole:
    """A slow pole-zero pair: its tail decays with ``time_constant_s`` and has a size of about ``residue``."""

    where: str             # "prefilter" or "closed loop"
    pole: complex
    zero: complex
    time_constant_s: float
    residue: float         # |1 - pole/zero|: the tail's size per unit step (first order estimate)

    def text(self) -> str:
        return (f"slow {self.where} dipole: pole {_c(self.pole)} near zero {_c(self.zero)} (time constant "
                f"{self.time_constant_s:.3g} s, a tail of about {self.residue:.2g} of the step)")


def _c(z: complex) -> str:
    return f"{z.real:.4g}" if abs(z.imag) < 1e-12 * max(1.0, abs(z)) else f"{z.real:.4g}{z.imag:+.4g}j"


@dataclass(frozen=True)
class TimeValidation:
    """Step responses of the family against the TL/TU step envelope (times in s, outputs per unit step)."""

    passed: bool
    worst_excursion: float
    at_time_s: float
    parameters: dict
    cases_outside: int
    n_plants: int
    disturbance_peak: float
    t: np.ndarray
    responses: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    disturbance: np.ndarray
    worst_plant: int = 0
    duration_s: float = 0.0
    window_reason: str = ""
    delay_s: float = 0.0
    dipoles: tuple[Dipole, ...] = ()
    fine_points: int = 0       # the first fine_points samples are the fine start window (the rest the long one)

    def to_dict(self) -> dict:
        """The JSON summary (no time series)."""
        return {"passed": self.passed, "worst_excursion": self.worst_excursion, "at_time_s": self.at_time_s,
                "parameters": dict(self.parameters), "cases_outside": self.cases_outside,
                "n_plants": self.n_plants, "disturbance_peak": self.disturbance_peak,
                "duration_s": self.duration_s, "window": self.window_reason, "dead_time_s": self.delay_s,
                "dipoles": [{"where": d.where, "pole": [d.pole.real, d.pole.imag], "zero": [d.zero.real, d.zero.imag],
                             "time_constant_s": d.time_constant_s, "residue": d.residue} for d in self.dipoles]}

    def line(self) -> str:
        return (f"time domain: {'PASS' if self.passed else 'FAIL'}: worst excursion outside the TL/TU step "
                f"envelope {self.worst_excursion:.4g} at t = {self.at_time_s:.3g} s ({self.cases_outside} of "
                f"{self.n_plants} plants outside); disturbance step peak {self.disturbance_peak:.4g}")

    def lines(self) -> list[str]:
        """:meth:`line`, the window and dead time used, and the slow dipoles."""
        out = [self.line(), f"  window {self.duration_s:.4g} s ({self.window_reason})"
               + (f"; plant dead time {self.delay_s:.4g} s simulated exactly" if self.delay_s else "")]
        out += [f"  warning: {d.text()}" for d in self.dipoles]
        return out


def _pade(tau: float, order: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Padé approximant of ``exp(-tau s)`` (num, den; highest power first): only to *size* the window."""
    n = order
    c = [math.factorial(2 * n - k) * math.factorial(n) / (math.factorial(2 * n) * math.factorial(k)
                                                         * math.factorial(n - k)) for k in range(n + 1)]
    num = np.array([c[k] * (-tau) ** k for k in range(n, -1, -1)])
    den = np.array([c[k] * tau ** k for k in range(n, -1, -1)])
    return num, den


def closed_loop_poles(plant_rational, controller_rational) -> np.ndarray:
    """Poles of ``C P / (1 + C P)`` (rad/s); a dead time by a Padé approximant (window sizing only)."""
    C, P = controller_rational, plant_rational
    num, den = np.polymul(C.num, P.num), np.polymul(C.den, P.den)
    tau = C.delay + P.delay
    if tau > 0:
        pn, pd = _pade(tau)
        num, den = np.polymul(num, pn), np.polymul(den, pd)
    return np.roots(np.polyadd(num, den))


def slow_dipoles(poles: np.ndarray, zeros: np.ndarray, where: str, slow_rad_s: float) -> list[Dipole]:
    """Pole-zero pairs closer than :data:`DIPOLE_REL_DISTANCE` (relative) with the pole slower than ``slow_rad_s``.

    Example
    -------
    >>> [d.time_constant_s for d in slow_dipoles(np.array([-0.1, -10.0]), np.array([-0.11]), "prefilter", 1.0)]
    [10.0]
    """
    out = []
    for p in poles:
        if not (p.real < 0) or abs(p) >= slow_rad_s or zeros.size == 0:
            continue
        z = zeros[np.argmin(np.abs(zeros - p))]
        if abs(z - p) <= DIPOLE_REL_DISTANCE * abs(p) and abs(z) > 0:
            out.append(Dipole(where, complex(p), complex(z), float(1 / -p.real), float(abs(1 - p / z))))
    return out


def _ss(num: np.ndarray, den: np.ndarray):
    """Controllable canonical state space ``(A, B, C, D)`` of a proper ``num/den``."""
    num = np.trim_zeros(np.asarray(num, dtype=float), "f")
    den = np.trim_zeros(np.asarray(den, dtype=float), "f")
    if num.size > den.size:
        raise SpecError("a dead-time loop with an improper part cannot be simulated")
    num, den = num / den[0], den / den[0]
    n = den.size - 1
    num = np.r_[np.zeros(den.size - num.size), num]
    D = num[0]
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), D
    A = np.zeros((n, n))
    A[0, :] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    Cm = (num[1:] - D * den[1:])[None, :]
    return A, B, Cm, D


def _zoh(A, B, dt):
    from scipy.linalg import expm

    n = A.shape[0]
    if n == 0:
        return A, B
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = A * dt, B * dt
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def simulate_delay_loop(controller_rational, plant_rational, t: np.ndarray, r: np.ndarray | float = 1.0,
                        d: np.ndarray | float = 0.0) -> np.ndarray:
    """Output of the loop ``u = C (r - y)``, ``y = P_r(s) e^{-tau s} (u + d)``, with the dead time exact.

    One plant of :func:`simulate_delay_family` (see there for the method).

    Parameters
    ----------
    controller_rational, plant_rational : qft.expr.Rational
        ``C`` (no dead time) and ``P`` (its ``delay`` in s, at least one step of ``t``).
    t : np.ndarray
        Uniform times in s starting at 0 (the step should divide the dead time).
    r, d : float or np.ndarray
        Reference and plant-input disturbance (per sample).

    Returns
    -------
    np.ndarray
        ``y`` at the times ``t``.
    """
    return simulate_delay_family(controller_rational, [plant_rational], t, r, d)[0]


def _foh(A, B, dt):
    """``(Phi, G0, G1)``: ``x+ = Phi x + G0 w_k + G1 (w_{k+1} - w_k)`` for an input linear over the step."""
    from scipy.linalg import expm

    n, q = A.shape[0], B.shape[1]
    M = np.zeros((n + 2 * q, n + 2 * q))
    M[:n, :n], M[:n, n:n + q], M[n:n + q, n + q:] = A * dt, B * dt, np.eye(q)
    E = expm(M)
    return E[:n, :n], E[:n, n:n + q], E[:n, n + q:]


def _window(problem, design, spec) -> tuple[float, float, str, list[Dipole]]:
    """``(duration_s, fast_rad_s, reason, dipoles)`` from the closed-loop, prefilter and TL/TU poles."""
    C = design.realized_controller.rational()
    F = design.prefilter.rational()
    env = np.r_[np.roots(spec.lower.rational().den), np.roots(spec.upper.rational().den)]
    env = env[env.real < 0]
    slow_env = float(np.abs(env.real).min()) if env.size else 1.0
    fast_env = float(np.abs(env).max()) if env.size else 1.0
    cl = np.concatenate([closed_loop_poles(problem.plant.rational(i), C) for i in range(problem.plant.n_plants)])
    fp = np.roots(F.den) if F.den.size > 1 else np.zeros(0)
    allp = np.r_[cl, fp]
    stable = allp[allp.real < -1e-12]
    slow = float(np.abs(stable.real).min()) if stable.size else slow_env
    if slow < slow_env:
        where = "a prefilter pole" if fp.size and np.isclose(np.abs(fp.real).min(), slow) else "a closed-loop pole"
        reason = f"8 time constants of the slowest pole, {where} at {-slow:.4g} rad/s"
    else:
        slow = slow_env
        reason = f"8 time constants of the slowest TL/TU pole, {-slow:.4g} rad/s"
    duration = min(8.0 / slow, MAX_DURATION_S)
    if duration == MAX_DURATION_S:
        reason += f" (capped at {MAX_DURATION_S:g} s)"
    bandwidth = max(fast_env, 1e-9)
    dip = slow_dipoles(fp, np.roots(F.num) if F.num.size > 1 else np.zeros(0), "prefilter", slow_env)
    r0 = problem.plant.rational(0)
    zs = np.r_[np.roots(C.num) if C.num.size > 1 else np.zeros(0), np.roots(r0.num) if r0.num.size > 1 else []]
    dip += slow_dipoles(closed_loop_poles(r0, C), zs, "closed loop", slow_env)
    return duration, bandwidth, reason, dip


def time_validation(problem, design: Design, duration_s: float | None = None, points: int = 2000) -> TimeValidation:
    """Step responses of ``F T`` for every plant against the steps of TL and TU.

    Parameters
    ----------
    problem : qft.spec.Problem
    design : qft.loop.Design
        Needs a controller and a prefilter; the realized controller is used.
    duration_s : float, optional
        Simulated time in s (default eight time constants of the slowest
        closed-loop, prefilter or TL/TU pole; the first ``8 /`` slowest TL/TU
        pole seconds are also simulated with ``points`` samples).
    points : int
        Samples of the fine start window (the long window has as many per
        TL/TU time scale, up to :data:`MAX_POINTS`).

    Returns
    -------
    TimeValidation
    """
    tracking = [s for s in problem.specs if s.type == "tracking"]
    if not tracking:
        raise SpecError("specs: time-domain validation needs a tracking spec (TL, TU)")
    if design.controller is None or design.prefilter is None:
        raise SpecError("controller/prefilter: time-domain validation needs both")
    spec = tracking[0]
    for name, expr in (("tracking lower", spec.lower), ("tracking upper", spec.upper),
                       ("prefilter", design.prefilter), ("controller", design.realized_controller)):
        if expr is not None and expr.rational().delay:
            raise SpecError(f"{name}: a dead time is not supported in the time-domain validation "
                            "(only the plant's)")
    impl = getattr(problem, "implementation", None)
    # a sampled-data design: the window from the same controller's continuous loop (it only sizes the
    # window); the responses are the discrete loop's (see _simulate_sampled)
    auto_duration, fast, reason, dipoles = _window(problem.continuous if impl is not None else problem, design, spec)
    env = np.r_[np.roots(spec.lower.rational().den), np.roots(spec.upper.rational().den)]
    env = env[env.real < 0]
    short = 8.0 / (float(np.abs(env.real).min()) if env.size else 1.0)
    if duration_s is not None:
        auto_duration, short, reason = float(duration_s), min(short, float(duration_s)), "as asked"
    delays = [problem.plant.rational(i).delay for i in range(problem.plant.n_plants)] if impl is None else \
        [problem.continuous.plant.rational(i).delay for i in range(problem.plant.n_plants)]
    windows = [np.linspace(0.0, short, points)]
    if auto_duration > short * 1.01:
        n_long = int(min(MAX_POINTS, max(points, math.ceil(auto_duration / short * points / 10))))
        windows.append(np.linspace(0.0, auto_duration, n_long))
    results = [_simulate(problem, design, spec, t, delays) for t in windows]
    # the worst over both windows; the plots show the long window when there is one
    (Y, lo, up, D), t = results[-1], windows[-1]
    exc_all = [np.maximum(Yw - upw, low - Yw) for (Yw, low, upw, _), tw in zip(results, windows)]
    k = int(np.argmax([e.max() for e in exc_all]))
    exc, tw = exc_all[k], windows[k]
    i, j = (int(x) for x in np.unravel_index(np.argmax(exc), exc.shape))
    worst = float(exc[i, j])
    outside = np.zeros(problem.plant.n_plants, dtype=bool)
    for e in exc_all:
        outside |= e.max(axis=1) > ENVELOPE_TOL
    Dmax = max(float(np.abs(r[3]).max()) for r in results)
    if len(windows) > 1:
        # keep the fine start for the plot: splice the short window before the long one
        t0, (Y0, lo0, up0, D0) = windows[0], results[0]
        keep = t > t0[-1]
        t = np.r_[t0, t[keep]]
        Y, lo, up, D = (np.c_[Y0, Y[:, keep]], np.r_[lo0, lo[keep]], np.r_[up0, up[keep]], np.c_[D0, D[:, keep]])
    return TimeValidation(bool(worst <= ENVELOPE_TOL), worst, float(tw[j]), problem.plant.parameters_of(i),
                          int(outside.sum()), problem.plant.n_plants, Dmax, t, Y, lo, up, D, i,
                          float(windows[-1][-1]), reason, float(max(delays)), tuple(dipoles),
                          windows[0].size if len(windows) > 1 else t.size)


def _simulate(problem, design, spec, t, delays):
    """``(Y, TL step, TU step, disturbance)`` of every plant on the uniform times ``t``."""
    if getattr(problem, "implementation", None) is not None:
        return _simulate_sampled(problem, design, spec, t)
    Cr = design.realized_controller.rational()
    Fr = design.prefilter.rational()
    if any(delays):
        return _simulate_delay(problem, Cr, Fr, spec, t)
    import control

    def tf(r):
        return control.tf(r.num, r.den)

    lo = control.step_response(tf(spec.lower.rational()), t).outputs
    up = control.step_response(tf(spec.upper.rational()), t).outputs
    C, F = tf(Cr), tf(Fr)
    ys, ds = [], []
    for i in range(problem.plant.n_plants):
        P = tf(problem.plant.rational(i))
        ys.append(control.step_response(F * control.feedback(C * P, 1), t).outputs)
        ds.append(control.step_response(control.feedback(P, C), t).outputs)
    return np.array(ys), lo, up, np.array(ds)


def _simulate_sampled(problem, design, spec, t):
    """:func:`_simulate` for a w-plane (``implementation:``) design: the discrete loop at its sample instants.

    The controller and prefilter run as their Tustin discretizations (what the design in ``w``
    is); each plant as its exact zero-order-hold equivalent with the implementation's delay and
    sensor filters (:func:`qft.implementation.discrete_plant`).  The responses are computed at the
    sample instants and interpolated linearly onto ``t`` (the intersample ripple is not part of it).
    """
    import control

    from .export.discretize import discretize
    from .implementation import discrete_plant

    impl = problem.implementation
    T = impl.dt
    n = int(math.ceil(t[-1] / T)) + 1
    if n > MAX_DELAY_STEPS:
        raise SpecError(f"--time: {n} samples at {impl.rate_hz:g} Hz exceed {MAX_DELAY_STEPS}: give a shorter "
                        "--time-duration")
    td = np.arange(n) * T
    def sections(sos):
        # a series of second-order sections in state space: well conditioned where the whole
        # polynomial (poles clustered near z = 1) is not
        out = None
        for row in np.atleast_2d(sos):
            s = control.ss(control.tf(row[:3], row[3:], T))
            out = s if out is None else s * out
        return out

    C = discretize(design.realized_controller, impl.rate_hz, "tustin", impl.prewarp_rad_s)
    F = discretize(design.prefilter, impl.rate_hz, "tustin", impl.prewarp_rad_s)
    Cz, Fz = sections(C.sos), sections(F.sos)

    def tf(r):
        return control.tf(r.num, r.den)

    lo = control.step_response(tf(spec.lower.rational()), t).outputs
    up = control.step_response(tf(spec.upper.rational()), t).outputs
    ys, ds = [], []
    cont = problem.continuous.plant
    for i in range(cont.n_plants):
        r = cont.rational(i)
        g, zeros, poles = discrete_plant(r.num, r.den, r.delay, impl)
        # polynomials in z (not scipy's z^-1 sections, whose zero padding would drop the plant's
        # relative degree: its samples of delay)
        num_z = np.real(g * np.poly(zeros)) if zeros.size else np.array([g])
        Pz = control.ss(control.tf(num_z, np.real(np.poly(poles)), T))
        y = control.step_response(Fz * control.feedback(Cz * Pz, 1), td).outputs
        d = control.step_response(control.feedback(Pz, Cz), td).outputs
        ys.append(np.interp(t, td, np.ravel(y)))
        ds.append(np.interp(t, td, np.ravel(d)))
    return np.array(ys), lo, up, np.array(ds)


#: Most time steps of one dead-time simulation (the step is then coarser than the loop asks for).
MAX_DELAY_STEPS = 400_000


def simulate_delay_family(controller_rational, plants, t: np.ndarray, r: np.ndarray | float = 1.0,
                          d: np.ndarray | float = 0.0) -> np.ndarray:
    """The loop ``u = C (r - y)``, ``y = P_r(s) e^{-tau s} (u + d)`` of every plant, the dead time exact.

    Controller and plant are one continuous linear system whose inputs are the reference and the
    plant's delayed input ``v(t) = u(t - tau) + d(t - tau)``; ``v`` is the system's own output ``tau``
    earlier, known from the stored history at the samples, and enters between samples by a
    first-order hold (the system is discretized exactly for inputs linear over a step).  The
    only approximation is that linear interpolation of ``v`` (and ``r``): O(dt^2), no Padé.
    All plants run as array rows of one time loop.

    Parameters
    ----------
    controller_rational : qft.expr.Rational
        ``C`` (proper, no dead time).
    plants : sequence of qft.expr.Rational
        Proper plants of one degree, each with a dead time of at least one step (rounded to whole
        steps: the step should divide them).
    t : np.ndarray
        Uniform times in s from 0.
    r, d : float or np.ndarray
        Reference and plant-input disturbance per sample.

    Returns
    -------
    np.ndarray
        ``(n_plants, n_times)`` outputs.
    """
    if controller_rational.delay:
        raise SpecError("controller: a dead time in the controller is not supported in the time domain")
    dt = float(t[1] - t[0])
    n, n_p = t.size, len(plants)
    Ac, Bc, Cc, Dc = _ss(controller_rational.num, controller_rational.den)
    ss = [_ss(P.num, P.den) for P in plants]
    if len({A.shape for A, *_ in ss}) != 1:
        raise ValueError("plants of different degrees")
    m = np.array([int(round(P.delay / dt)) for P in plants])
    if np.any(m < 1):
        raise ValueError("every plant needs a dead time of at least one step")
    nc, npl = Ac.shape[0], ss[0][0].shape[0]
    nz = nc + npl
    cc = Cc[0] if Cc.size else np.zeros(nc)
    Phi = np.zeros((n_p, nz, nz))
    G0 = np.zeros((n_p, nz, 2))
    G1 = np.zeros((n_p, nz, 2))
    Hy = np.zeros((n_p, nz))      # y = Hy z + Dp v
    Hu = np.zeros((n_p, nz))      # u = Hu z + Dc r - Dc Dp v (u_hist stores u + d)
    Dp = np.zeros(n_p)
    for i, (Ap, Bp, Cp, Dpi) in enumerate(ss):
        cp = Cp[0] if Cp.size else np.zeros(npl)
        A = np.zeros((nz, nz))
        B = np.zeros((nz, 2))                    # inputs (r, v)
        A[:nc, :nc] = Ac
        A[:nc, nc:] = -Bc @ cp[None, :]
        A[nc:, nc:] = Ap
        B[:nc, 0] = Bc[:, 0] if nc else 0.0
        B[:nc, 1] = -Bc[:, 0] * Dpi if nc else 0.0
        B[nc:, 1] = Bp[:, 0] if npl else 0.0
        Phi[i], G0[i], G1[i] = _foh(A, B, dt)
        Hy[i, nc:] = cp
        Hu[i, :nc] = cc
        Hu[i, nc:] = -Dc * cp
        Dp[i] = Dpi
    rr = np.broadcast_to(np.asarray(r, dtype=float), (n,))
    dd = np.broadcast_to(np.asarray(d, dtype=float), (n,))
    z = np.zeros((n_p, nz))
    u_hist = np.zeros((n_p, n))
    y = np.zeros((n_p, n))
    rows = np.arange(n_p)

    def v_at(k):
        # the plant's input u + d, delayed by its dead time (0 before it arrives)
        back = k - m
        return np.where(back >= 0, u_hist[rows, np.maximum(back, 0)], 0.0)

    v = v_at(0)
    for k in range(n):
        y[:, k] = np.einsum("pi,pi->p", Hy, z) + Dp * v
        u_hist[:, k] = np.einsum("pi,pi->p", Hu, z) + Dc * rr[k] - Dc * Dp * v + dd[k]
        if k == n - 1:
            break
        v_next = v_at(k + 1)                     # m >= 1: already in the history
        w0 = np.stack([np.full(n_p, rr[k]), v], axis=1)
        # v jumps where the delayed input starts (u jumps at t = 0 for a step through a biproper C):
        # hold it over the step before the jump instead of ramping into it
        dv = np.where(k + 1 - m == 0, 0.0, v_next - v)
        dw = np.stack([np.full(n_p, rr[k + 1] - rr[k]), dv], axis=1)
        z = np.einsum("pij,pj->pi", Phi, z) + np.einsum("pij,pj->pi", G0, w0) + np.einsum("pij,pj->pi", G1, dw)
        v = v_next
    return y


def _simulate_delay(problem, Cr, Fr, spec, t):
    """The same with the plant's dead time kept exact (:func:`simulate_delay_family`).

    The step is at most a thirtieth of the time constant of the highest design frequency (the
    first-order hold's error is O(dt^2): 2.6e-3 of the step at dt = 1e-4 s on a loop with a
    closed-loop peak of 12 dB) and divides the smallest dead time; the other dead times are
    rounded to it (by at most half a step).
    """
    from scipy.signal import lti, step

    plants = [problem.plant.rational(i) for i in range(problem.plant.n_plants)]
    dt0 = min(float(t[1] - t[0]), 1.0 / (30.0 * float(problem.frequencies.max())))
    dt0 = max(dt0, float(t[-1]) / MAX_DELAY_STEPS)
    taus = [P.delay for P in plants if P.delay > 0]
    g = min(taus) if taus else dt0
    dt = g / max(1, math.ceil(g / dt0))
    tt = np.arange(0.0, t[-1] + dt / 2, dt)
    _, lo = step(lti(spec.lower.rational().num, spec.lower.rational().den), T=tt)
    _, up = step(lti(spec.upper.rational().num, spec.upper.rational().den), T=tt)
    # the prefilter's step response is the reference of the loop
    _, rF = step(lti(Fr.num, Fr.den), T=tt)
    delayed = [i for i, P in enumerate(plants) if P.delay > 0]
    Y, D = np.zeros((len(plants), tt.size)), np.zeros((len(plants), tt.size))
    groups: dict[tuple[int, int], list[int]] = {}
    for i in delayed:                             # one time loop per plant degree
        groups.setdefault((plants[i].num.size, plants[i].den.size), []).append(i)
    for rows in groups.values():
        fam = [plants[i] for i in rows]
        Y[rows] = simulate_delay_family(Cr, fam, tt, r=rF)
        D[rows] = simulate_delay_family(Cr, fam, tt, r=0.0, d=1.0)
    rest = [i for i, P in enumerate(plants) if P.delay == 0]
    if rest:
        import control

        C, F = control.tf(Cr.num, Cr.den), control.tf(Fr.num, Fr.den)
        for i in rest:
            P = control.tf(plants[i].num, plants[i].den)
            Y[i] = control.step_response(F * control.feedback(C * P, 1), tt).outputs
            D[i] = control.step_response(control.feedback(P, C), tt).outputs
    idx = np.clip(np.searchsorted(tt, t), 0, tt.size - 1)
    return Y[:, idx], lo[idx], up[idx], D[:, idx]
