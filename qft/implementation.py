"""The processor's implementation of a continuous design: sampled-data design in the w-plane.

A spec's ``implementation:`` block says how the controller will run::

    implementation:
      rate_hz: 400              # loop rate (sample period T = 1/rate_hz)
      delay_samples: 1          # computation delay: the command is applied this many samples late
      method: tustin            # how the continuous controller becomes discrete (the only one designed for)
      prewarp_rad_s: 20         # optional: Tustin matched at this frequency
      sensor_filters:           # filters between the plant's output and the sampler (the IMU-rate filters)
        - {lowpass2p_hz: 80}    # 2nd-order Butterworth
        - {lowpass1p_hz: 200}   # 1st order

The design then sees the loop exactly as the processor runs it, at the sample instants.  Each plant
``P`` (with its dead time) is discretized exactly with the zero-order hold, together with the sensor
filters: ``Pd(z) = Z{H0 Fs P}``, times ``z^-d`` for the computation delay.  The bilinear map

    ``z = (1 + w/K) / (1 - w/K)``,  ``K = 2/T`` (or ``w_p / tan(w_p T/2)`` when prewarped)

takes the unit circle to the imaginary axis: ``z = e^{j w T}`` is ``w = j K tan(w T / 2)``.  A
continuous controller ``C`` designed against the plants ``Pw(w) = Pd(z(w)) z(w)^-d`` becomes the
discrete ``Cd(z) = C(K (z - 1)/(z + 1))``, which is the Tustin discretization of ``C`` with that
``K``: the loop ``C(w) Pw(w)`` on the w-axis *is* ``Cd Pd`` on the unit circle.  Bounds, the
automatic design, the checker (its whole-axis certificate covers ``0 <= w < pi/T``) and closed-loop
stability (left half w-plane = inside the unit circle) need nothing else: they run on the w-plane
problem that :func:`w_problem` builds.  This is the w-plane (bilinear) design of the discrete QFT
literature (Houpis, Rasmussen & Garcia-Sanz, *Quantitative Feedback Theory*, the w'-plane chapter).

What the w-plane changes, and every report says:

- frequencies are w-plane frequencies ``nu = K tan(omega T / 2)`` (rad/s); ``nu`` equals ``omega``
  within 1 % below ``omega = 0.17 / T`` (fs/37) and goes to infinity at the Nyquist frequency;
  :func:`real_omega` maps back;
- a frequency-dependent weight or tracking model ``W(s)`` is judged as ``W(nu)``: its Tustin
  equivalent, evaluated on the unit circle (constant weights are unchanged);
- the verdict holds at the sample instants (the discrete loop); the intersample ripple of the
  hold is not part of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from .errors import SpecError
from .expr import Expression, _trim  # exact zeros only: powers of w differ by K^n

if TYPE_CHECKING:
    from .spec import Problem

__all__ = ["Implementation", "SensorFilter", "parse_implementation", "w_problem", "real_omega", "w_omega",
           "discrete_plant", "to_w", "MAX_RATE_HZ"]

#: Loop rates above this are refused (no flight controller runs its attitude loop faster).
MAX_RATE_HZ = 100_000.0
#: At most this many samples of computation delay.
MAX_DELAY_SAMPLES = 16
#: At most this many samples of delay in all (the plant's dead time and the computation delay): each
#: sample is one more pole of every w-plane plant, and the exact tests grow with the degree (8 samples
#: took 34 s to check, 20 took 224 s).
MAX_TOTAL_DELAY_SAMPLES = 10

_KEYS = {"rate_hz", "delay_samples", "method", "prewarp_rad_s", "sensor_filters", "hold"}
_FILTER_KINDS = {"lowpass2p_hz": 2, "lowpass1p_hz": 1}


@dataclass(frozen=True)
class SensorFilter:
    """A filter between the plant's output and the sampler: ``order`` 1 or 2 (Butterworth) at ``cutoff_hz``."""

    order: int
    cutoff_hz: float

    def tf(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` in ``s``, highest power first, unit DC gain.

        Example
        -------
        >>> num, den = SensorFilter(1, 1 / (2 * math.pi)).tf()
        >>> num.tolist(), den.tolist()
        ([1.0], [1.0, 1.0])
        """
        wc = 2 * math.pi * self.cutoff_hz
        if self.order == 1:
            return np.array([1.0]), np.array([1.0 / wc, 1.0])
        return np.array([1.0]), np.array([1.0 / wc**2, math.sqrt(2.0) / wc, 1.0])

    def text(self) -> str:
        return f"{'2-pole' if self.order == 2 else '1-pole'} low-pass at {self.cutoff_hz:g} Hz"


@dataclass(frozen=True)
class Implementation:
    """How the processor runs the loop (see the module docstring).

    Parameters
    ----------
    rate_hz : float
        Loop rate, Hz.
    delay_samples : int
        Computation delay in samples (0: the command is applied at the sample it is computed from).
    method : str
        ``"tustin"`` (the only one: it is what makes the w-plane design exact).
    prewarp_rad_s : float or None
        Tustin prewarped to match at this frequency (below the Nyquist frequency).
    sensor_filters : tuple of SensorFilter
        Filters between the plant output and the sampler (continuous: the IMU-rate filters of a flight
        controller run ~10 times faster than its loop).
    """

    rate_hz: float
    delay_samples: int = 1
    method: str = "tustin"
    prewarp_rad_s: float | None = None
    sensor_filters: tuple[SensorFilter, ...] = ()

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return 1.0 / self.rate_hz

    @property
    def k(self) -> float:
        """The bilinear constant ``K`` (1/s): ``2/T``, or ``w_p / tan(w_p T / 2)`` when prewarped."""
        if self.prewarp_rad_s is None:
            return 2.0 / self.dt
        return self.prewarp_rad_s / math.tan(self.prewarp_rad_s * self.dt / 2.0)

    @property
    def nyquist_rad_s(self) -> float:
        return math.pi / self.dt

    def describe(self) -> str:
        parts = [f"{self.rate_hz:g} Hz", f"zero-order hold, {self.delay_samples}-sample computation delay",
                 "Tustin" + (f" prewarped at {self.prewarp_rad_s:g} rad/s" if self.prewarp_rad_s else "")]
        parts += [f.text() for f in self.sensor_filters]
        return ", ".join(parts)

    def to_dict(self) -> dict:
        return {"rate_hz": self.rate_hz, "delay_samples": self.delay_samples, "method": self.method,
                "prewarp_rad_s": self.prewarp_rad_s,
                "sensor_filters": [{f"lowpass{f.order}p_hz": f.cutoff_hz} for f in self.sensor_filters]}


def parse_implementation(body, col, key: str = "implementation") -> Implementation | None:
    """Validate the ``implementation:`` block; problems go to ``col`` (a spec collector), None after one."""
    if not isinstance(body, dict):
        col.add(key, f"expected a mapping with rate_hz (and delay_samples, method, prewarp_rad_s, "
                     f"sensor_filters), got {type(body).__name__}")
        return None
    col.unknown(key, body, _KEYS)
    ok = True

    def number(name, lo, hi, default=None, integer=False):
        nonlocal ok
        if name not in body:
            return default
        v = body[name]               # present: null is an error, never "not given"
        if isinstance(v, str):
            try:
                v = float(v)         # YAML 1.1 reads 4e2 (no decimal point) as text
            except ValueError:
                pass
        if v is None or isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and type(v) is not int) \
                or not math.isfinite(float(v)) or not lo <= v <= hi:
            col.add(f"{key}.{name}", f"expected {'an integer' if integer else 'a number'} in [{lo:g}, {hi:g}], "
                                     f"got {v!r}")
            ok = False
            return None
        return int(v) if integer else float(v)

    if "rate_hz" not in body:
        col.add(f"{key}.rate_hz", "missing: the loop rate in Hz (e.g. rate_hz: 400)")
        ok = False
    rate = number("rate_hz", 1e-3, MAX_RATE_HZ)
    if rate is not None and rate <= 0:
        col.add(f"{key}.rate_hz", f"expected a positive rate, got {rate!r}")
        ok = False
    delay = number("delay_samples", 0, MAX_DELAY_SAMPLES, default=1, integer=True)
    method = body.get("method", "tustin")
    if method != "tustin":
        col.add(f"{key}.method", f"expected 'tustin' (the discretization the w-plane design is exact for), "
                                 f"got {method!r}; zoh and matched are available at export only")
        ok = False
    hold = body.get("hold", "zoh")
    if hold != "zoh":
        col.add(f"{key}.hold", f"expected 'zoh' (the zero-order hold), got {hold!r}")
        ok = False
    prewarp = number("prewarp_rad_s", 1e-12, 1e12)
    if prewarp is not None and rate is not None and prewarp >= math.pi * rate:
        col.add(f"{key}.prewarp_rad_s", f"{prewarp:g} rad/s is at or above the Nyquist frequency "
                                        f"{math.pi * rate:g} rad/s of {rate:g} Hz")
        ok = False
    filters = []
    raw = body.get("sensor_filters", [])
    if not isinstance(raw, list):
        col.add(f"{key}.sensor_filters", "expected a list such as [{lowpass2p_hz: 80}]")
        ok = False
        raw = []
    for i, item in enumerate(raw):
        where = f"{key}.sensor_filters[{i}]"
        if not isinstance(item, dict) or len(item) != 1 or next(iter(item)) not in _FILTER_KINDS:
            col.add(where, f"expected one of {{lowpass2p_hz: F}} or {{lowpass1p_hz: F}}, got {item!r}")
            ok = False
            continue
        (kind, hz), = item.items()
        if isinstance(hz, bool) or not isinstance(hz, (int, float)) or not math.isfinite(float(hz)) or hz <= 0:
            col.add(f"{where}.{kind}", f"expected a positive cutoff in Hz, got {hz!r}")
            ok = False
            continue
        filters.append(SensorFilter(_FILTER_KINDS[kind], float(hz)))
    if not ok or rate is None or delay is None:
        return None
    return Implementation(rate, delay, "tustin", prewarp, tuple(filters))


# --------------------------------------------------------------------------
def w_omega(omega, impl: Implementation) -> np.ndarray:
    """The w-plane frequency ``nu = K tan(omega T / 2)`` (rad/s) of real frequencies ``omega`` (rad/s).

    Example
    -------
    >>> impl = Implementation(400.0)
    >>> float(w_omega(20.0, impl)).__round__(4), float(real_omega(w_omega(20.0, impl), impl)).__round__(12)
    (20.0042, 20.0)
    """
    return impl.k * np.tan(np.asarray(omega, dtype=float) * impl.dt / 2.0)


def real_omega(nu, impl: Implementation) -> np.ndarray:
    """The real frequency ``omega = (2/T) atan(nu / K)`` (rad/s) of w-plane frequencies ``nu``."""
    return 2.0 / impl.dt * np.arctan(np.asarray(nu, dtype=float) / impl.k)


def _integral(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{A t}, int_0^t e^{A s} ds B)`` by one matrix exponential (valid for singular ``A``)."""
    from scipy.linalg import expm

    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * t)
    return E[:n, :n], E[:n, n:]


def discrete_plant(num, den, delay_s: float, impl: Implementation):
    """Exact zero-order-hold equivalent ``Pd(z) = Z{H0 Fs P} z^-d`` of ``num/den e^{-delay s}``, factored.

    The sensor filters ``Fs`` are in series before the sampler; a dead time that is not a whole
    number of samples is exact too (the modified z-transform: the delayed input switches inside the
    sample interval).  The poles are mapped exactly (``z = e^{p T}``: an integrator is ``z = 1``
    exactly, a delay sample ``z = 0``); the zeros are the roots of the numerator of the discretized
    state-space model.

    Parameters
    ----------
    num, den : array_like
        The plant's polynomials in ``s``, highest power first.
    delay_s : float
        The plant's dead time, s.
    impl : Implementation

    Returns
    -------
    (gain, zeros, poles)
        ``Pd(z) = gain prod(z - zeros) / prod(z - poles)`` (complex arrays; conjugate pairs).

    Example
    -------
    ``1/s`` held at T = 0.1 s with no computation delay is ``0.1/(z - 1)``:

    >>> g, z, p = discrete_plant([1.0], [1.0, 0.0], 0.0, Implementation(10.0, delay_samples=0))
    >>> round(g, 12), z.tolist(), p.tolist()
    (0.1, [], [(1+0j)])
    """
    num, den = np.atleast_1d(np.asarray(num, dtype=float)), np.atleast_1d(np.asarray(den, dtype=float))
    for f in impl.sensor_filters:
        fn, fd = f.tf()
        num, den = np.convolve(num, fn), np.convolve(den, fd)
    T = impl.dt
    m = int(math.floor(delay_s / T + 1e-12))
    r = delay_s - m * T
    if r < 1e-12 * T:
        r = 0.0
    den_t = _trim(den)          # exact zeros only: a filter's leading coefficient may be ~1e-16 of the rest
    poles_s = np.roots(den_t) if den_t.size > 1 else np.zeros(0, dtype=complex)
    A, B, C, d0 = _realize(num, den)
    if A.size == 0:                                    # a static gain
        nz = np.array([d0])
        extra = m + (1 if r else 0)
    elif r == 0.0:
        Phi, Gam = _integral(A, B, T)
        nz = _ss_num(Phi, Gam, C, d0, np.real(np.poly(np.exp(poles_s * T))))
        extra = m
    else:
        # x[k+1] = Phi x[k] + G0 u[k-m] + G1 u[k-m-1]; y[k] = C x[k] + D u[k-m-1]
        Phi, _ = _integral(A, B, T)
        E0, G0 = _integral(A, B, T - r)
        _, Ir = _integral(A, B, r)
        char = np.real(np.poly(np.exp(poles_s * T)))
        n0 = _ss_num(Phi, G0, C, 0.0, char)
        n1 = _ss_num(Phi, E0 @ Ir, C, 0.0, char)
        # (n0 z + n1 + D char) / (char z): one more pole at z = 0
        nz = np.polyadd(np.polyadd(np.convolve(n0, [1.0, 0.0]), n1), d0 * char)
        extra = m + 1
    extra += impl.delay_samples
    nz = _trim(nz)            # exact zeros only: a Markov parameter may be ~T^5 and still real
    zeros = np.roots(nz) if nz.size > 1 else np.zeros(0, dtype=complex)
    poles = np.r_[np.exp(poles_s * T), np.zeros(extra)].astype(complex)
    return float(nz[0]), zeros.astype(complex), poles


def _realize(num, den):
    """Controllable canonical form ``(A, B, C, d0)`` of a proper ``num/den`` (polynomials in ``s``)."""
    num, den = _trim(num), _trim(den)
    if num.size > den.size:
        raise SpecError(f"implementation: the plant (with its sensor filters) is improper: numerator degree "
                        f"{num.size - 1} above denominator degree {den.size - 1}")
    num, den = num / den[0], den / den[0]
    n = den.size - 1
    num = np.r_[np.zeros(n + 1 - num.size), num]
    d0 = float(num[0])
    rest = num[1:] - d0 * den[1:]                       # strictly proper part, s^(n-1) ... s^0
    A = np.zeros((n, n))
    if n:
        A[0, :] = -den[1:]
        A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    if n:
        B[0, 0] = 1.0
    C = rest[None, :].astype(float)
    return A, B, C, d0


def _ss_num(Phi, Gam, C, d0, char):
    """The numerator of ``C (zI - Phi)^-1 Gam + d0`` over ``char(z) = det(zI - Phi)``, highest power first.

    ``C adj(zI - Phi) Gam = sum_k C M_k Gam z^(n-k)``, ``M_1 = I``, ``M_(k+1) = Phi M_k + char[k] I``
    (Faddeev-LeVerrier with the characteristic coefficients given, from the exactly mapped poles):
    the first coefficient is the Markov parameter ``C Gam`` itself, however small, with no
    cancellation between two characteristic polynomials.
    """
    n = Phi.shape[0]
    num = np.zeros(n + 1)
    M = np.eye(n)
    for k in range(1, n + 1):
        num[k] = float((C @ M @ Gam)[0, 0])
        M = Phi @ M + char[k] * np.eye(n)
    return num + d0 * np.asarray(char, dtype=float)


def to_w(gain: float, zeros, poles, k: float) -> tuple[np.ndarray, np.ndarray]:
    """``gain prod(z - zeros)/prod(z - poles)`` with ``z = (1 + w/k)/(1 - w/k)``: polynomials in ``w``.

    Each factor ``z - c`` is ``((1 + c) w / k + (1 - c)) / (1 - w/k)``: a root ``c = 1`` maps to
    ``w = 0`` exactly, ``c = -1`` to no finite root, and the difference of the counts leaves
    ``(1 - w/k)`` factors (zeros at ``w = k``, the image of ``z = infinity``).

    Example
    -------
    ``1/z`` (one sample) is ``(1 - w/k)/(1 + w/k)``:

    >>> n, d = to_w(1.0, [], [0.0], 2.0)
    >>> n.tolist(), d.tolist()
    ([-0.5, 1.0], [0.5, 1.0])
    """
    zeros, poles = np.asarray(zeros, dtype=complex), np.asarray(poles, dtype=complex)

    def product(roots):
        out = np.array([1.0 + 0j])
        for c in roots:
            out = np.convolve(out, [(1 + c) / k, 1 - c])
        return out

    num, den = gain * product(zeros), product(poles)
    extra = poles.size - zeros.size
    for _ in range(max(extra, 0)):
        num = np.convolve(num, [-1.0 / k, 1.0])
    for _ in range(max(-extra, 0)):
        den = np.convolve(den, [-1.0 / k, 1.0])
    return _trim(np.real(num)), _trim(np.real(den))      # w powers differ by K^n: no relative trim


def w_problem(problem: Problem, impl: Implementation) -> Problem:
    """The w-plane problem of ``problem`` run as ``impl`` says (see the module docstring).

    The plant set becomes one exact rational member in ``w`` per plant (labelled with its
    parameters), the design frequencies ``nu = K tan(omega T/2)``; the specs are unchanged (judged
    in ``w``).  The returned problem keeps ``implementation`` and the continuous problem as
    ``continuous`` (for export, time responses and flight).

    Raises
    ------
    SpecError
        A design frequency at or above the Nyquist frequency, or a measured (FRD) member.
    """
    from .interop import _poly_text
    from .plant import NO_GRID, Member, Plant

    plant = problem.plant
    if plant.measured_members():
        raise SpecError("implementation: a family with measured (FRD) members has no model to discretize; "
                        "identify it at the loop rate instead")
    nyq = impl.nyquist_rad_s
    bad = problem.frequencies[problem.frequencies >= nyq]
    if bad.size:
        raise SpecError(f"frequencies: {', '.join(f'{w:g}' for w in bad)} rad/s at or above the Nyquist frequency "
                        f"{nyq:g} rad/s of implementation.rate_hz = {impl.rate_hz:g}")
    members = []
    worst = max(plant.rational(i).delay for i in range(plant.n_plants))
    total = worst / impl.dt + impl.delay_samples
    if total > MAX_TOTAL_DELAY_SAMPLES:
        raise SpecError(f"plant: a dead time of {worst:g} s is {worst / impl.dt:.3g} samples at implementation.rate_hz "
                        f"= {impl.rate_hz:g}; with implementation.delay_samples = {impl.delay_samples} that is "
                        f"{total:.3g} samples of delay, above the {MAX_TOTAL_DELAY_SAMPLES} a w-plane design supports "
                        "(each sample adds a pole to every plant): lower the rate, or design the continuous loop "
                        "(without implementation:) and check the export")
    for i in range(plant.n_plants):
        r = plant.rational(i)
        g, zeros, poles = discrete_plant(r.num, r.den, r.delay, impl)
        nw, dw = to_w(g, zeros, poles, impl.k)
        text = f"({_poly_text(nw)})/({_poly_text(dw)})"      # in w, written with the letter s
        members.append(Member(plant.label_of(i), model=Expression.parse(text, allowed_names=())))
    wplant = Plant(NO_GRID, plant.parameters, plant.values, tuple(members))
    return replace(problem, plant=wplant, frequencies=w_omega(problem.frequencies, impl),
                   implementation=impl, continuous=problem)


def discrete_in_w(sos, impl: Implementation) -> Expression:
    """A discrete filter's second-order sections as the rational function of ``w`` it is on the unit circle.

    ``Cd(z)`` with ``z = (1 + w/K)/(1 - w/K)``: the exported (or float32-quantized) controller,
    checked on the w-plane problem exactly as the design was.  Zeros at ``z = -1`` (Tustin's image
    of ``s = infinity``) leave no finite zero in ``w``.

    Example
    -------
    The Tustin image of ``1/(s + 1)`` at 10 Hz is ``1/(w + 1)`` again:

    >>> from qft.export.discretize import discretize
    >>> d = discretize(Expression.parse("1/(s + 1)"), 10.0, "tustin")
    >>> e = discrete_in_w(d.sos, Implementation(10.0))
    >>> bool(abs(complex(e.freqresp(3.0)) - 1 / (3j + 1)) < 1e-12)
    True
    """
    from scipy.signal import sos2zpk

    from .interop import _poly_text

    zeros, poles, gain = sos2zpk(np.asarray(sos, dtype=float))
    # sos2zpk pads every section to order 2: drop the pairs of roots at z = 0 on both sides
    zeros, poles = list(zeros), list(poles)
    for c in [c for c in zeros if c == 0]:
        if 0 in poles:
            zeros.remove(c)
            poles.remove(0)
    zeros_a, poles_a = np.asarray(zeros, dtype=complex), np.asarray(poles, dtype=complex)
    nw, dw = to_w(float(gain), zeros_a, poles_a, impl.k)
    return Expression.parse(f"({_poly_text(nw)})/({_poly_text(dw)})", allowed_names=())


def discrete_loop_in_w(dc, df, impl: Implementation):
    """The loop of discrete controller ``dc`` (and prefilter ``df``) on the w-plane problem (continuous in ``w``)."""
    from .loop import ContinuousLoop

    loop = ContinuousLoop(discrete_in_w(dc.sos, impl), None if df is None else discrete_in_w(df.sos, impl))
    loop.description = f"discrete controller at {impl.rate_hz:g} Hz, exact (w-plane: {impl.describe()})"
    return loop


def w_plane_note(impl: Implementation, nu_max: float) -> str:
    """What a report of a w-plane problem must say about its frequencies and verdict (one line)."""
    real = float(real_omega(nu_max, impl))
    return (f"sampled-data design ({impl.describe()}): the loop is judged exactly at the sample instants, in the "
            f"w-plane; every omega above (and in templates.csv and bounds.csv) is nu = K tan(omega T/2) "
            f"with K = {impl.k:.6g} 1/s (real omega = "
            f"(2/T) atan(nu/K): {nu_max:g} rad/s is {real:.6g} rad/s; the axis ends at the Nyquist frequency "
            f"{impl.nyquist_rad_s:.6g} rad/s); frequency-dependent weights are judged as their Tustin "
            "equivalents")
