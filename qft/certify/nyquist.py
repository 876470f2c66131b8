"""Closed-loop stability with an exact dead time: a certified Nyquist count.

For ``L(s) = N(s)/D(s) e^{-s tau}`` the closed-loop roots are the zeros of the
quasi-polynomial ``Q(s) = D(s) + N(s) e^{-s tau}``; a Pade approximant of the
dead time (what :func:`qft.loop.continuous_stability` uses) is wrong once
``omega tau`` is large, and a lightly damped resonance far above the design
band can then be called stable when it is not.  This module decides from the
*exact* frequency response instead:

``Z = P + N_cw``
    ``Z`` closed-loop roots with ``Re s > 0``, ``P`` open-loop poles (roots of
    ``D``) with ``Re s > 0``, ``N_cw`` clockwise encirclements of ``-1`` by
    ``L(j omega)``, ``omega`` from ``-inf`` to ``inf``, the contour indented to
    the right of the imaginary-axis poles of ``D``.

Every ingredient is exact or certified:

- ``P`` is an exact count: the Routh-Hurwitz theorem in Cauchy-index form,
  ``D(j w) = U(w) + j V(w)``, a Sturm chain of ``U, V`` on the exact rational
  values of the float coefficients (:func:`rhp_root_count`).  The
  imaginary-axis roots of ``D`` are ``gcd(U, V)``, found exactly too.
- The tail: ``W_tail^2`` is a certified upper bound of the real roots of
  ``|N(j w)|^2 - |D(j w)|^2`` as a polynomial in ``x = w^2`` (a Sturm count
  of zero roots above it, exact sign at it), so ``|L(j w)| < 1`` for every
  ``w > W_tail``: ``1 + L`` stays in the right half-plane and no encirclement
  of ``-1`` can happen there (nor on the large arc, ``|e^{-s tau}| <= 1``).
- On ``[0, W_tail]`` the phase is tracked on intervals ``[c - r, c + r]``
  accepted only when ``|Q(j w) - Q(j c)| < |Q(j c)|`` on the whole interval
  is *proved* (Taylor majorant of each polynomial, exact for a polynomial,
  plus ``|e^{-j t tau} - 1| <= |t| tau`` for the dead time, plus a bound of
  the floating-point evaluation error); then the phase moves by less than
  pi/2 on the interval and the winding number is exact.  Intervals that fail
  are bisected (the adaptive step).
- Indentations: writing ``D = A D1`` with ``A`` the imaginary-axis factor of
  ``D`` (integrators: ``A = s^m``), the tracked function is
  ``H = (1 + L) A / B = Q / (D1 B)`` with ``B = (s + c)^deg A``.  ``A/B`` has
  neither zeros nor poles inside the indented contour, so ``H`` and ``1 + L``
  have the same encirclement count, and ``A/B`` carries exactly the phase of
  the quarter-circle indentations (``-m pi/2`` each side of a pole of order
  ``m``); ``H`` is finite on the whole axis, so no limit at the pole is taken.
- If ``|1 + L|`` (relative to ``1 + |L|``) falls below 1e-12 the loop has a
  closed-loop root on (or within rounding of) the imaginary axis: marginal,
  reported not stable.

Pade only *suggests* roots: :func:`characteristic_roots` refines seeds by
Newton on the exact ``Q(s)``; it never decides the verdict.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

__all__ = ["DelayStability", "delay_stability", "family_delay_stability", "characteristic_roots",
           "rhp_root_count", "abs2_poly", "certified_sign_beyond", "MARGINAL_TOL"]

#: ``|Q(j w)| <= MARGINAL_TOL (|D(j w)| + |N(j w)|)`` (that is ``|1 + L|`` about
#: 1e-12 of ``1 + |L|``) counts as a closed-loop root on the imaginary axis.
MARGINAL_TOL = 1e-12

#: Above this degree the exact (rational-arithmetic) Sturm chains get slow and
#: the float Taylor bounds lose their meaning; such loops are undecidable here.
MAX_CERTIFY_DEGREE = 60

_EPS = np.finfo(float).eps


# ----------------------------------------------------------------------------------------------
# exact polynomials: lists of Fraction, highest power first
# ----------------------------------------------------------------------------------------------

def _ptrim(p):
    i = 0
    while i < len(p) - 1 and p[i] == 0:
        i += 1
    return list(p[i:]) if p else [Fraction(0)]


def _fr(p) -> list:
    """The exact rational values of float coefficients (highest power first), leading zeros trimmed."""
    return _ptrim([Fraction(float(c)) for c in np.atleast_1d(np.asarray(p, dtype=float))])


def _is_zero(p) -> bool:
    return all(c == 0 for c in p)


def _deg(p) -> int:
    p = _ptrim(p)
    return -1 if _is_zero(p) else len(p) - 1


def _padd(a, b):
    n = max(len(a), len(b))
    a = [Fraction(0)] * (n - len(a)) + list(a)
    b = [Fraction(0)] * (n - len(b)) + list(b)
    return _ptrim([x + y for x, y in zip(a, b)])


def _pscale(a, k):
    return _ptrim([k * x for x in a])


def _psub(a, b):
    return _padd(a, _pscale(b, Fraction(-1)))


def _pmul(a, b):
    out = [Fraction(0)] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        if x:
            for j, y in enumerate(b):
                out[i + j] += x * y
    return _ptrim(out)


def _pdivmod(a, b):
    a, b = _ptrim(a), _ptrim(b)
    if _is_zero(b):
        raise ZeroDivisionError("polynomial division by zero")
    if len(a) < len(b):
        return [Fraction(0)], a
    rem = list(a)
    q = [Fraction(0)] * (len(a) - len(b) + 1)
    lead = b[0]
    for i in range(len(q)):
        f = rem[i] / lead
        q[i] = f
        if f:
            for j in range(1, len(b)):
                rem[i + j] -= f * b[j]
        rem[i] = Fraction(0)
    return _ptrim(q), _ptrim(rem[len(q):] or [Fraction(0)])


def _monic(p):
    p = _ptrim(p)
    return p if _is_zero(p) else [c / p[0] for c in p]


def _pgcd(a, b):
    a, b = _monic(a), _monic(b)
    while not _is_zero(b):
        a, b = b, _monic(_pdivmod(a, b)[1])
    return a


def _peval(p, x):
    v = Fraction(0)
    for c in p:
        v = v * x + c
    return v


def _pder(p):
    n = len(p) - 1
    return _ptrim([c * (n - i) for i, c in enumerate(p[:-1])]) if n > 0 else [Fraction(0)]


def _sign(x) -> int:
    return (x > 0) - (x < 0)


def _variations(signs) -> int:
    s = [x for x in signs if x != 0]
    return sum(1 for a, b in zip(s, s[1:]) if a != b)


def _sturm_chain(f0, f1):
    chain = [_ptrim(f0), _ptrim(f1)]
    while not _is_zero(chain[-1]):
        r = _pdivmod(chain[-2], chain[-1])[1]
        if _is_zero(r):
            break
        # a positive rescaling keeps the signs and the numbers small
        r = [-c / abs(r[0]) for c in r]
        chain.append(r)
    return [c for c in chain if not _is_zero(c)]


def _sign_at_inf(p, negative=False):
    d = len(p) - 1
    s = _sign(p[0])
    return -s if (negative and d % 2) else s


def _real_roots_above(p, lo) -> int:
    """Number of distinct real roots of exact ``p`` in ``(lo, inf)`` (Sturm)."""
    p = _ptrim(p)
    if _deg(p) <= 0:
        return 0
    chain = _sturm_chain(p, _pder(p))
    lo = Fraction(lo)
    return _variations([_sign(_peval(c, lo)) for c in chain]) - _variations([_sign_at_inf(c) for c in chain])


def _uv(p):
    """``p(j w) = U(w) + j V(w)`` for exact ``p`` (highest first); U, V exact in ``w``."""
    n = len(p) - 1
    U = [Fraction(0)] * (n + 1)
    V = [Fraction(0)] * (n + 1)
    for i, c in enumerate(p):
        k = n - i                     # power of s
        ring = k % 4                  # j^k = 1, j, -1, -j
        if ring == 0:
            U[i] = c
        elif ring == 1:
            V[i] = c
        elif ring == 2:
            U[i] = -c
        else:
            V[i] = -c
    return _ptrim(U), _ptrim(V)


def abs2_poly(p) -> list:
    """``|p(j w)|^2`` as an exact polynomial in ``x = w^2`` (list of Fraction, highest first).

    Example
    -------
    >>> [int(c) for c in abs2_poly([1.0, 1.0])]        # |j w + 1|^2 = x + 1
    [1, 1]
    """
    p = p if (isinstance(p, list) and p and isinstance(p[0], Fraction)) else _fr(p)
    U, V = _uv(p)
    e = _padd(_pmul(U, U), _pmul(V, V))      # even in w
    n = len(e) - 1                            # even degree
    return _ptrim([c for i, c in enumerate(e) if (n - i) % 2 == 0])


def _axis_factor(p):
    """``(A, D1)``: ``p = A D1`` exactly, ``A`` monic real from ``gcd(U, V)``.

    ``A`` holds every imaginary-axis root of ``p`` and the pairs ``(r, -r)``
    of roots symmetric about the origin; ``A(j w)`` is ``j^k`` times a real
    polynomial in ``w``, so its phase is constant between its real roots.
    """
    g = _uv_gcd(p)[0]
    d = len(g) - 1
    if d <= 0:
        return [Fraction(1)], p
    A = []
    for i, c in enumerate(g):              # c multiplies w^(d - i)
        if i % 2:
            assert c == 0, "gcd(U, V) of a real polynomial is even or odd in w"
            A.append(Fraction(0))
        else:
            A.append(c * (-1) ** (i // 2))  # w = -j s
    A = _monic(A)
    D1, rem = _pdivmod(p, A)
    assert _is_zero(rem), "the imaginary-axis factor divides the polynomial"
    return A, D1


def _distinct_real_roots(p) -> int:
    """Distinct real roots of exact ``p`` (Sturm, whole line)."""
    p = _ptrim(p)
    if _deg(p) <= 0:
        return 0
    chain = _sturm_chain(p, _pder(p))
    return (_variations([_sign_at_inf(c, negative=True) for c in chain])
            - _variations([_sign_at_inf(c) for c in chain]))


def _real_roots_with_multiplicity(p) -> int:
    """Real roots of exact ``p`` counted with multiplicity (Yun's square-free split, then Sturm)."""
    p = _monic(_ptrim(p))
    if _deg(p) <= 0:
        return 0
    a = _pgcd(p, _pder(p))
    b = _pdivmod(p, a)[0]
    c = _pdivmod(_pder(p), a)[0]
    d = _psub(c, _pder(b))
    count, i = 0, 1
    while _deg(b) > 0:
        a = _pgcd(b, d) if not _is_zero(d) else _monic(b)
        count += i * _distinct_real_roots(a)
        b = _pdivmod(b, a)[0]
        c = _pdivmod(d, a)[0] if not _is_zero(d) else [Fraction(0)]
        d = _psub(c, _pder(b))
        i += 1
    return count


def _uv_gcd(p):
    """``gcd(U, V)`` for ``p(j w) = U + j V``: common roots of ``p(s)`` and ``p(-s)`` (as ``w = -j s``)."""
    U, V = _uv(p)
    if _is_zero(U) or _is_zero(V):
        return _monic(V if _is_zero(U) else U), U, V
    return _pgcd(U, V), U, V


def _rhp_exact(p) -> tuple[int, int]:
    """``(roots with Re > 0, roots on the imaginary axis)`` of exact ``p``, with multiplicity."""
    p = _ptrim(p)
    n = len(p) - 1
    if n <= 0:
        return 0, 0
    g, U, V = _uv_gcd(p)
    # g holds the axis roots (real w) and the pairs (r, -r) off the axis (complex w): only the
    # real roots of g are axis roots of p
    n_axis = _real_roots_with_multiplicity(g)
    n1 = n - n_axis
    if n1 == 0:
        return 0, n_axis
    # Cauchy index of V/U over the real line by a Sturm chain (common factors cancel)
    chain = _sturm_chain(U, V)
    index = (_variations([_sign_at_inf(c, negative=True) for c in chain])
             - _variations([_sign_at_inf(c) for c in chain]))
    du, dv = len(U) - 1, len(V) - 1
    end = 0.0
    if dv > du:
        s_plus = _sign(V[0]) * _sign(U[0])
        s_minus = s_plus * (-1) ** (dv - du)
        end = (s_plus - s_minus) / 2
    turns = end - index                   # Delta arg p1(j w) / pi = n_left - n_right
    n_right2 = n1 - turns
    assert n_right2 == int(n_right2) and int(n_right2) % 2 == 0 and 0 <= n_right2 <= 2 * n1, (n1, turns)
    return int(n_right2) // 2, n_axis


def rhp_root_count(p) -> tuple[int, int]:
    """Exact count of the roots of a real polynomial in ``Re s > 0`` and on the imaginary axis.

    The coefficients (highest power first) are taken as the exact rational
    values of the floats; the count is the Routh-Hurwitz theorem in
    Cauchy-index form (a Sturm chain of the real and imaginary parts of
    ``p(j w)``), with the imaginary-axis roots ``gcd(U, V)`` divided out.

    Returns
    -------
    (int, int)
        Roots with positive real part, roots on the imaginary axis (with
        multiplicity).

    Example
    -------
    >>> rhp_root_count([1.0, -1.0, 0.0, 0.0])     # s^3 - s^2: roots 1, 0, 0
    (1, 2)
    """
    return _rhp_exact(_fr(p))


def _fujiwara(p) -> Fraction:
    p = _ptrim(p)
    n = len(p) - 1
    if n <= 0:
        return Fraction(0)
    b = 0.0
    for k in range(1, n + 1):
        c = abs(float(p[k] / p[0]))
        if k == n:
            c /= 2
        b = max(b, c ** (1.0 / k))
    return Fraction(2.0 * b * (1 + 1e-9) + 1e-300)


def certified_sign_beyond(p, start=0.0) -> Fraction:
    """A certified ``X >= start`` with ``p(x)`` of the sign of its leading coefficient for every ``x >= X``.

    ``p`` is an exact polynomial (list of Fraction, highest first, or float
    coefficients).  The candidate comes from the largest real root found by
    :func:`numpy.roots`; it is accepted only when a Sturm count finds no real
    root of ``p`` above it and the exact sign there is the leading one
    (otherwise it is enlarged, up to the Fujiwara bound of all roots).

    Example
    -------
    >>> X = certified_sign_beyond([Fraction(-1), Fraction(0), Fraction(4)])  # 4 - x^2 < 0 beyond 2
    >>> bool(2 < X < 2.00001)
    True
    """
    p = p if (isinstance(p, list) and p and isinstance(p[0], Fraction)) else _fr(p)
    p = _ptrim(p)
    start = Fraction(float(start))
    if _deg(p) <= 0:
        return start
    lead = _sign(p[0])
    with np.errstate(all="ignore"):
        r = np.roots(np.array([float(c) for c in p]))
    real = r.real[np.abs(r.imag) <= 1e-6 * np.maximum(1.0, np.abs(r))]
    cand = float(real.max()) if real.size else 0.0
    cand = max(cand, float(start))
    X = Fraction(cand * (1 + 1e-9) + 1e-300) if cand > 0 else max(start, Fraction(0))
    fuj = max(_fujiwara(p), start)
    for _ in range(80):
        if _sign(_peval(p, X)) == lead and _real_roots_above(p, X) == 0:
            return X
        X = min(fuj, X * 2 + Fraction(1, 10 ** 12)) if X < fuj else fuj
        if X == fuj and _sign(_peval(p, X)) == lead:
            return X
    raise AssertionError("the Fujiwara bound bounds every root")


# ----------------------------------------------------------------------------------------------
# certified interval bounds of a polynomial on the imaginary axis
# ----------------------------------------------------------------------------------------------

class _AxisPoly:
    """``p(j w)`` on intervals ``|w - c| <= r``: value at ``c``, variation majorant, rounding bound.

    ``p(j(c + t)) = sum_k p_k(jc) (j t)^k`` with ``p_k = p^(k)/k!``, so
    ``|p(j(c+t)) - p(jc)| <= sum_{k>=1} |p_k(jc)| r^k`` exactly (a polynomial
    has a finite Taylor series).  The Taylor coefficients come from one
    Vandermonde matrix product for all centres.
    """

    def __init__(self, coeffs):
        a = np.asarray(coeffs, dtype=float)[::-1].copy()       # lowest power first
        n = a.size - 1
        T = np.zeros((n + 1, n + 1))
        for k in range(n + 1):
            for j in range(n + 1 - k):
                T[k, j] = math.comb(k + j, k) * a[k + j]
        self.n = n
        self.TT = T.T.copy()
        self.abs_a = np.abs(a)

    def at(self, c, r):
        z = 1j * np.asarray(c, dtype=float)
        Z = np.vander(z, self.n + 1, increasing=True)
        P = Z @ self.TT
        val = P[:, 0]
        if self.n:
            pw = np.asarray(r, dtype=float)[:, None] ** np.arange(1, self.n + 1)
            delta = (np.abs(P[:, 1:]) * pw).sum(axis=1) * (1 + 1e-12)
        else:
            delta = np.zeros(val.shape)
        err = (4 * self.n + 8) * _EPS * (np.abs(Z) @ self.abs_a)
        return val, delta, err

    def value(self, c):
        z = 1j * np.asarray(c, dtype=float)
        return np.vander(z, self.n + 1, increasing=True) @ self.TT[:, 0]


def _scaled(p_frac, sigma):
    """Float coefficients of ``p(sigma s)`` (highest first)."""
    n = len(p_frac) - 1
    return np.array([float(c * sigma ** (n - i)) for i, c in enumerate(p_frac)])


# ----------------------------------------------------------------------------------------------
# the verdict
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class DelayStability:
    """Closed-loop stability of ``N/D e^{-s tau}`` under unity negative feedback.

    Attributes
    ----------
    stable : bool
        True only when proved: no closed-loop root with ``Re s >= 0``.
    n_unstable : int
        Closed-loop roots with ``Re s > 0`` (``Z``); -1 when not counted
        (marginal, undecidable, or infinitely many for a neutral loop).
    method : str
        How the verdict was reached (``nyquist``, ``polynomial``, ``marginal``,
        ``neutral`` or ``undecidable`` first, then a description).
    w_tail : float
        rad/s; ``|N/D (j w)| < 1`` for every ``w > w_tail`` (0 when none).
    steps : int
        Certified phase-tracking intervals on ``[0, w_tail]``.
    detail : str
        ``P``, ``N_cw``, imaginary-axis poles, the marginal frequency ...
    open_loop_rhp : int
        ``P``, open-loop poles with ``Re s > 0`` (exact count); -1 if unknown.
    encirclements : int
        ``N_cw``, clockwise encirclements of -1; 0 when not counted.
    axis_poles : int
        Open-loop poles on the imaginary axis (indented), with multiplicity.
    marginal_omega : float or None
        rad/s where ``|1 + L|`` vanished (marginal case).
    elapsed_s : float
        Wall time of the decision.
    """

    stable: bool
    n_unstable: int
    method: str
    w_tail: float
    steps: int
    detail: str
    open_loop_rhp: int = -1
    encirclements: int = 0
    axis_poles: int = 0
    marginal_omega: float | None = None
    elapsed_s: float = 0.0

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass
class _Trace:
    """What the phase tracking saw (for Newton seeds): scaled frequencies and ``|1 + L|``-like values."""

    omega: np.ndarray
    rel: np.ndarray


def _track(Ds, Ns, Ms, tau_s, max_intervals, deadline):
    """Certified phase of ``H = (Ds + Ns e^{-j v tau_s}) / Ms`` on ``v`` in ``[0, 1]``.

    Returns ``(delta_theta, theta0, phi_end, steps, marginal_v, trace, failure)``.
    """
    TD, TN, TM = _AxisPoly(Ds), _AxisPoly(Ns), _AxisPoly(Ms)
    n0 = int(min(max(64, 8 * math.ceil(tau_s)), 1 << 16))
    edges = np.linspace(0.0, 1.0, n0 + 1)
    lo, hi = edges[:-1], edges[1:]
    acc_lo, acc_hi = [], []
    seen_w, seen_rel = [], []
    steps = 0
    evals = 0
    while lo.size:
        if evals > max_intervals or time.perf_counter() > deadline:
            return None, None, None, steps, None, None, "budget exhausted before the phase was certified"
        evals += lo.size
        c = 0.5 * (lo + hi)
        r = 0.5 * (hi - lo)
        D0, dD, eD = TD.at(c, r)
        N0, dN, eN = TN.at(c, r)
        M0, dM, eM = TM.at(c, r)
        E = np.exp(-1j * tau_s * c)
        q = D0 + N0 * E
        aq_abs = np.abs(q)
        scale = np.abs(D0) + np.abs(N0)
        rel = aq_abs / np.where(scale > 0, scale, 1.0)
        seen_w.append(c)
        seen_rel.append(rel)
        tiny = aq_abs <= MARGINAL_TOL * scale
        if np.any(tiny):
            k = int(np.argmin(np.where(tiny, rel, np.inf)))
            return None, None, None, steps, float(c[k]), _Trace(np.concatenate(seen_w), np.concatenate(seen_rel)), None
        var_q = dD + dN + np.abs(N0) * np.minimum(2.0, r * tau_s) + eD + eN + 8 * _EPS * np.abs(N0) * (1 + tau_s * c)
        aq = var_q / aq_abs
        am = (dM + eM) / np.abs(M0)
        with np.errstate(divide="ignore"):
            gamma = np.where(am < 1, (1 + aq) / (1 - am) - 1, np.inf)
        ok = gamma <= 0.9
        acc_lo.append(lo[ok])
        acc_hi.append(hi[ok])
        steps += int(ok.sum())
        bad = ~ok
        if np.any(bad & (r <= 4 * _EPS * np.maximum(c, 1e-300))):
            return None, None, None, steps, None, None, "phase step underflow (a root within rounding of the axis)"
        mid = c[bad]
        lo = np.concatenate([lo[bad], mid])
        hi = np.concatenate([mid, hi[bad]])
    a = np.concatenate(acc_lo)
    b = np.concatenate(acc_hi)
    pts = np.unique(np.concatenate([a, b, [0.0, 1.0]]))
    D0 = TD.value(pts)
    N0 = TN.value(pts)
    M0 = TM.value(pts)
    q = D0 + N0 * np.exp(-1j * tau_s * pts)
    H = q / M0
    dtheta = float(np.angle(H[1:] / H[:-1]).sum())
    theta0 = float(np.angle(H[0]))
    if H[0].real < 0:
        theta0 = math.pi
    elif H[0].real > 0:
        theta0 = 0.0
    F_end = q[-1] / D0[-1]
    trace = _Trace(np.concatenate(seen_w), np.concatenate(seen_rel))
    return dtheta, theta0, float(np.angle(F_end)), steps, None, trace, None


def _decide(num, den, tau, budget_s=30.0, max_intervals=20_000_000, method="auto"):
    t0 = time.perf_counter()
    deadline = t0 + budget_s

    def out(**kw):
        return DelayStability(elapsed_s=time.perf_counter() - t0, **kw), trace

    trace = None
    if not (math.isfinite(tau) and tau >= 0):
        raise ValueError(f"tau = {tau!r}: the dead time must be finite and >= 0 (s)")
    if method not in ("auto", "nyquist"):
        raise ValueError(f"method = {method!r}; valid choices: auto, nyquist")
    N = _fr(num)
    D = _fr(den)
    if _is_zero(D):
        raise ValueError("den is the zero polynomial")
    if _deg(N) > _deg(D):
        raise ValueError(f"the loop is improper: deg num = {_deg(N)} > deg den = {_deg(D)}")
    if max(_deg(N), _deg(D)) > MAX_CERTIFY_DEGREE:
        return out(stable=False, n_unstable=-1, method="undecidable: degree too high",
                   w_tail=math.nan, steps=0,
                   detail=f"degree {_deg(D)} above the limit {MAX_CERTIFY_DEGREE} of the certified count")
    P, n_axis_d = _rhp_exact(D)
    if _is_zero(N):
        st = P == 0 and n_axis_d == 0
        return out(stable=st, n_unstable=P, method="polynomial: L = 0, roots of den (exact count)",
                   w_tail=0.0, steps=0, detail=f"P = {P}, {n_axis_d} den roots on the axis",
                   open_loop_rhp=P, axis_poles=n_axis_d)
    if tau == 0 and method == "auto":
        Z, n_axis = _rhp_exact(_padd(D, N))
        if n_axis:
            return out(stable=False, n_unstable=Z, method="marginal: polynomial D + N has imaginary-axis roots",
                       w_tail=0.0, steps=0, detail=f"{n_axis} closed-loop roots on the imaginary axis, {Z} in Re s > 0",
                       open_loop_rhp=P, axis_poles=n_axis_d)
        return out(stable=Z == 0, n_unstable=Z, method="polynomial: exact root count of D + N (Cauchy index)",
                   w_tail=0.0, steps=0, detail=f"Z = {Z} closed-loop roots in Re s > 0",
                   open_loop_rhp=P, axis_poles=n_axis_d)
    if _deg(N) == _deg(D):
        ratio = abs(N[0] / D[0])
        if ratio >= 1:
            if ratio > 1 and tau > 0:
                return out(stable=False, n_unstable=-1,
                           method=f"neutral: |N/D| -> {float(ratio):.6g} > 1 at infinity: "
                                  "infinitely many roots in Re s > 0",
                           w_tail=math.inf, steps=0,
                           detail="d0 + n0 e^{-s tau} = 0 has a chain of roots at Re s = ln|n0/d0|/tau > 0",
                           open_loop_rhp=P, axis_poles=n_axis_d)
            return out(stable=False, n_unstable=-1,
                       method="undecidable: |N/D| -> 1 at infinity, no tail where |L| < 1",
                       w_tail=math.inf, steps=0, detail="a neutral loop with |n0/d0| = 1 is at best marginal",
                       open_loop_rhp=P, axis_poles=n_axis_d)
    A, D1 = _axis_factor(D)
    k_axis = len(A) - 1               # degree of the factor that B = (s + sigma)^k_axis replaces
    P1 = _rhp_exact(D1)[0] if k_axis else P
    if n_axis_d:
        # a common imaginary-axis root of N and D is a closed-loop root on the axis
        gN, _, _ = _uv_gcd(N) if _deg(N) > 0 else ([Fraction(1)], None, None)
        common = _pgcd(_uv_gcd(D)[0], gN) if _deg(gN) > 0 else [Fraction(1)]
        if _distinct_real_roots(common) > 0 or (N[-1] == 0 and D[-1] == 0):
            return out(stable=False, n_unstable=-1,
                       method="marginal: N and D share an imaginary-axis root (a closed-loop root on the axis)",
                       w_tail=math.nan, steps=0, detail="common factor of N and D on the imaginary axis",
                       open_loop_rhp=P, axis_poles=n_axis_d)
    # the tail: |N|^2 - |D|^2 < 0 for every x >= X
    f = _psub(abs2_poly(N), abs2_poly(D))
    X = certified_sign_beyond(f)
    if _sign(f[0]) >= 0:       # cannot happen after the checks above
        raise AssertionError("the tail polynomial has a non-negative leading coefficient")
    w_tail = math.sqrt(float(X))
    if w_tail == 0.0 and k_axis == 0:
        # |L| < 1 on the whole axis (and |1 + L| > 0): no encirclement at all, Z = P
        F0 = float(N[-1] / D[-1]) if D[-1] != 0 else math.inf
        assert 1 + F0 > 0
        return out(stable=P == 0, n_unstable=P, method="nyquist: |L(j w)| < 1 on the whole axis, Z = P",
                   w_tail=0.0, steps=0, detail=f"P = {P}, N_cw = 0 (small gain)", open_loop_rhp=P,
                   encirclements=0, axis_poles=0)
    sigma = Fraction(w_tail) if w_tail > 0 else Fraction(1)
    # H = Q / (D1 (s + sigma)^k) in the scaled variable s = sigma s'
    B = [Fraction(1)]
    for _ in range(k_axis):
        B = _pmul(B, [Fraction(1), Fraction(1)])
    big = max(abs(c) for c in _scaled(D, sigma)) or 1.0
    Ds = _scaled(D, sigma) / big
    Ns = _scaled(N, sigma) / big
    Ms1 = _scaled(D1, sigma)
    Ms = np.polymul(Ms1 / (np.abs(Ms1).max() or 1.0), [float(c) for c in B])
    tau_s = float(tau * sigma)
    dtheta, theta0, phi_end, steps, marg, trace, failure = _track(Ds, Ns, Ms, tau_s, max_intervals, deadline)
    if failure:
        return out(stable=False, n_unstable=-1, method=f"undecidable: {failure}", w_tail=w_tail, steps=steps,
                   detail=f"P = {P}, {n_axis_d} axis poles", open_loop_rhp=P, axis_poles=n_axis_d)
    if marg is not None:
        wm = marg * float(sigma)
        return out(stable=False, n_unstable=-1,
                   method="marginal: |1 + L(j w)| < 1e-12 (1 + |L|): a closed-loop root on the imaginary axis",
                   w_tail=w_tail, steps=steps, detail=f"|1 + L| vanishes near omega = {wm:.12g} rad/s",
                   open_loop_rhp=P, axis_poles=k_axis, marginal_omega=wm)
    theta_end = theta0 + dtheta
    k_turns = (theta_end - phi_end - k_axis * math.pi / 4) / (2 * math.pi)
    k_int = round(k_turns)
    if abs(k_turns - k_int) > 1e-6:
        return out(stable=False, n_unstable=-1, method="undecidable: the phase did not close", w_tail=w_tail,
                   steps=steps, detail=f"turns = {k_turns!r}", open_loop_rhp=P, axis_poles=n_axis_d)
    n_cw_h = int(round(theta0 / math.pi)) - 2 * k_int      # encirclements of 0 by H: Z - P1
    n_cw = n_cw_h + P1 - P                                  # of -1 by L: Z - P
    Z = P + n_cw
    if Z < 0:
        return out(stable=False, n_unstable=-1, method="undecidable: negative root count (internal)",
                   w_tail=w_tail, steps=steps, detail=f"P = {P}, N_cw = {n_cw}", open_loop_rhp=P,
                   axis_poles=n_axis_d)
    ax = f", {n_axis_d} imaginary-axis poles indented" if n_axis_d else ""
    return out(stable=Z == 0, n_unstable=Z,
               method="nyquist: winding of 1 + L(j w) with the exact dead time, certified phase steps on "
                      "[0, w_tail], tail |L| < 1 beyond; P by an exact Cauchy-index count",
               w_tail=w_tail, steps=steps, detail=f"Z = P + N_cw = {P} + {n_cw}{ax}",
               open_loop_rhp=P, encirclements=n_cw, axis_poles=n_axis_d)


def delay_stability(num_L, den_L, tau, *, budget_s: float = 30.0, method: str = "auto") -> DelayStability:
    """Certified closed-loop stability of ``L(s) = N(s)/D(s) e^{-s tau}`` (unity negative feedback).

    Parameters
    ----------
    num_L, den_L : array_like
        Real coefficients of ``N`` and ``D``, highest power first;
        ``deg N <= deg D``.
    tau : float
        Dead time in s (>= 0).  With ``tau = 0`` the roots of ``D + N`` are
        counted exactly instead (unless ``method="nyquist"``).
    budget_s : float
        Wall-time budget in s for the phase tracking; when exceeded the
        verdict is ``undecidable`` (not stable).
    method : {"auto", "nyquist"}
        ``"nyquist"`` forces the winding count also for ``tau = 0`` (a check
        of the count against the exact polynomial one).

    Returns
    -------
    DelayStability
        ``stable`` only when proved; ``n_unstable`` the closed-loop roots in
        ``Re s > 0`` (``Z = P + N_cw``).

    Example
    -------
    ``2 e^{-s}/(s + 1)`` is stable, ``2.4 e^{-s}/(s + 1)`` is not (critical gain 2.262):

    >>> delay_stability([2.0], [1.0, 1.0], 1.0).stable
    True
    >>> r = delay_stability([2.4], [1.0, 1.0], 1.0)
    >>> r.stable, r.n_unstable
    (False, 2)
    """
    return _decide(num_L, den_L, float(tau), budget_s=budget_s, method=method)[0]


# ----------------------------------------------------------------------------------------------
# Newton-refined characteristic roots (Pade seeds): an estimate, never the verdict
# ----------------------------------------------------------------------------------------------

def _pade(tau, order):
    n = order
    c = [math.factorial(2 * n - k) * math.factorial(n) / (math.factorial(2 * n) * math.factorial(k)
                                                            * math.factorial(n - k)) for k in range(n + 1)]
    den = np.array([c[k] * tau ** k for k in range(n + 1)])[::-1]
    num = np.array([c[k] * (-tau) ** k for k in range(n + 1)])[::-1]
    return num, den


def characteristic_roots(num_L, den_L, tau, *, pade_orders=(4, 8, 16), seeds=(), tol=1e-12):
    """Roots of ``D(s) + N(s) e^{-s tau}`` found by Newton from Pade roots and other seeds.

    The seeds are the roots of ``D pd + N pn`` for Pade approximants of the
    given orders, the roots of ``D`` (closed-loop roots near lightly damped
    open-loop poles) and ``seeds``; each is refined by Newton on the exact
    quasi-polynomial.  Only converged, distinct roots are returned, sorted by
    decreasing real part.  This finds roots, it does not prove that none is
    missing: :func:`delay_stability` decides.

    Returns
    -------
    np.ndarray
        Complex roots (rad/s), rightmost first.

    Example
    -------
    >>> r = characteristic_roots([1.0], [1.0, 0.0], math.pi / 2)     # s + e^{-s pi/2}: roots +-j
    >>> bool(abs(r[0].real) < 1e-9 and abs(abs(r[0].imag) - 1) < 1e-9)
    True
    """
    N = np.trim_zeros(np.atleast_1d(np.asarray(num_L, dtype=float)), "f")
    D = np.trim_zeros(np.atleast_1d(np.asarray(den_L, dtype=float)), "f")
    if N.size == 0:
        N = np.zeros(1)
    dN, dD = np.polyder(N), np.polyder(D)
    start = [np.roots(D)] if D.size > 1 else []
    for n in pade_orders if tau > 0 else ():
        pn, pd = _pade(tau, n)
        start.append(np.roots(np.polyadd(np.polymul(D, pd), np.polymul(N, pn))))
    if tau == 0:
        start.append(np.roots(np.polyadd(D, N)))
    start.append(np.asarray(list(seeds), dtype=complex))
    z = np.concatenate([np.asarray(s, dtype=complex).ravel() for s in start]) if start else np.zeros(0, complex)
    z = z[np.isfinite(z)]
    with np.errstate(all="ignore"):
        for _ in range(80):
            E = np.exp(-tau * z)
            Q = np.polyval(D, z) + np.polyval(N, z) * E
            dQ = np.polyval(dD, z) + (np.polyval(dN, z) - tau * np.polyval(N, z)) * E
            step = Q / dQ
            step = np.where(np.isfinite(step), step, 0)
            z = z - step
            if np.all(np.abs(step) <= tol * (1 + np.abs(z))):
                break
        E = np.exp(-tau * z)
        Q = np.polyval(D, z) + np.polyval(N, z) * E
        scale = np.abs(np.polyval(np.abs(D), np.abs(z))) + np.abs(np.polyval(np.abs(N), np.abs(z)) * E)
        ok = np.isfinite(z) & (np.abs(Q) <= 1e-9 * np.maximum(scale, 1e-300))
    roots: list[complex] = []
    for s in sorted(z[ok], key=lambda v: -v.real):
        if all(abs(s - t) > 1e-7 * (1 + abs(t)) for t in roots):
            roots.append(complex(s))
    return np.array(roots, dtype=complex)


def _axis_seeds(trace: _Trace | None, sigma: float, k: int = 12):
    """Frequencies (times j) of the deepest local minima of ``|1 + L| / (1 + |L|)`` along the tracked axis."""
    if trace is None or trace.omega.size < 3:
        return []
    order = np.argsort(trace.omega)
    w, rel = trace.omega[order], trace.rel[order]
    m = np.flatnonzero((rel[1:-1] <= rel[:-2]) & (rel[1:-1] <= rel[2:])) + 1
    m = m[np.argsort(rel[m])][:k]
    return [1j * float(w[i]) * sigma for i in m]


def family_delay_stability(problem, controller_rational):
    """Closed-loop stability of every plant of ``problem`` with ``controller_rational``, certified.

    Same result type and fields as :func:`qft.loop.continuous_stability`
    (:class:`qft.report.Stability`); loops with a dead time are decided by
    :func:`delay_stability` (exact Nyquist count), loops without by an exact
    root count of ``D + N``.  ``max_pole_real`` (and each unstable plant's) is
    the real part of the rightmost root found by Newton on the exact
    characteristic function from Pade and axis seeds: exact when the number
    of roots found in ``Re s > 0`` equals the certified count, otherwise an
    estimate; NaN (the method says so) when the search found no root.

    Parameters
    ----------
    problem : qft.spec.Problem
        Its ``plant.rational(i)`` gives each plant as a ``Rational``.
    controller_rational : qft.expr.Rational
        The controller (``.num``, ``.den``, ``.delay``).

    Returns
    -------
    qft.report.Stability
    """
    from ..report import PlantStability, Stability, UnstablePlant

    plant = problem.plant
    unstable = []
    records = []
    nominal_stable = True
    worst = -math.inf
    estimated = 0
    missing = 0
    methods = set()
    times = []
    for i in range(plant.n_plants):
        L = controller_rational * plant.rational(i)
        res, trace = _decide(L.num, L.den, float(L.delay))
        times.append(res.elapsed_s)
        methods.add(res.method.split(":")[0])
        sigma = res.w_tail if (res.w_tail and math.isfinite(res.w_tail)) else 1.0
        seeds = _axis_seeds(trace, sigma)
        if res.marginal_omega is not None:
            seeds.append(1j * res.marginal_omega)
        roots = characteristic_roots(L.num, L.den, float(L.delay), seeds=seeds)
        if roots.size:
            re = float(roots[0].real)
            if res.n_unstable <= 0 or int(np.sum(roots.real > 0)) != res.n_unstable:
                estimated += 1          # all RHP roots found only when the count matches
        else:
            re = math.nan
            missing += 1
        if math.isfinite(re):
            worst = max(worst, re)
        if not res.stable:
            unstable.append(UnstablePlant(plant.parameters_of(i), re))
            if i == 0:
                nominal_stable = False
        how = res.method.split(":")[0]
        records.append(PlantStability(plant.parameters_of(i), bool(res.stable),
                                      _HOW.get(how, how), res.detail, re))
    if missing and not math.isfinite(worst):
        worst = math.nan
    verdict = ("certified Nyquist count on the exact dead time (Z = P + N_cw)"
               if any(m == "nyquist" for m in methods) else "exact root count of num(CP) + den(CP)")
    other = sorted(m for m in methods if m not in ("nyquist", "polynomial"))
    if other:
        verdict += "; not decided for some plants (" + ", ".join(other) + ")"
    poles = ("max_pole_real: rightmost root by Newton on den + num e^{-s tau} from Pade seeds"
             + (f" (an estimate for {estimated} plants)" if estimated else "")
             + (f", NaN for {missing} plants where no root converged" if missing else ""))
    # (no timing in the method: reports stay reproducible)
    return Stability(not unstable, nominal_stable, tuple(unstable), plant.n_plants, worst, f"{verdict}; {poles}",
                     plants=tuple(records))


#: the per-plant method names of :class:`qft.report.PlantStability`
_HOW = {"nyquist": "Nyquist count, exact dead time", "polynomial": "exact root count (Cauchy index)",
        "marginal": "marginal (a root on the imaginary axis)", "neutral": "neutral type (not decided)",
        "undecidable": "not decided"}
