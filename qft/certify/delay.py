"""Whole-axis magnitude verdicts of weight specs for one loop with a dead time.

For one plant ``P = Np/Dp e^{-s tau_p}`` and controller ``C = Nc/Dc e^{-s tau_c}``
the loop is ``L = R e^{-s tau}``, ``R = N/D`` (``N = Nc Np``, ``D = Dc Dp``).
Every weight spec's closed-loop quantity is ``|X(j w)| / |D(j w) + N(j w) e^{-j w tau}|``
with ``X`` = ``N`` (``|T|``), ``D`` (``|S|``), ``Np Dc`` (``|P S|``) or ``Nc Dp``
(``|C S|``), and the spec ``|quantity| <= |W|`` (``W = Wn/Wd``) reads
``rho(w) = |X Wd| / (|Wn| |D + N e^{-j w tau}|) <= 1``.  In this polynomial form
an integrator makes no singularity at ``w = 0``, so the subdivision starts at
``w = 0`` (the perturbation bound ``|e^{-j t tau} - 1| <= |t| tau`` of the
first interval is the low-frequency argument).

- ``[0, Omega]``: branch and bound on intervals ``|w - c| <= r``.  Each
  polynomial has an exact Taylor majorant ``|p(j(c + t)) - p(jc)| <=
  sum_k |p_k(jc)| r^k``; with the dead time term this gives a certified upper
  bound of ``rho`` on the interval (plus a floating-point error bound).
  Intervals whose bound is <= 1 are done; a centre with ``rho > 1`` is a
  counterexample (refined to the local peak); the rest are bisected.
- ``[Omega, inf)``: ``|R| <= eps`` there (``Omega^2`` a certified bound of the
  roots of ``|N|^2 - eps^2 |D|^2`` in ``x = w^2``), so ``|T| <= |R|/(1 - eps)``,
  ``|S| <= 1/(1 - eps)``, ``|PS| <= |P|/(1 - eps)``, ``|CS| <= |C|/(1 - eps)``;
  each is a polynomial inequality in ``x`` decided exactly (sign at ``Omega^2``,
  Sturm count above).  If it fails, ``eps`` shrinks (``Omega`` grows); if the
  matching lower bound (``1 + eps``) also violates the weight somewhere in
  the tail, that is a counterexample.

The verdict is for the frequency response; closed-loop stability is a separate
question (:func:`qft.certify.nyquist.delay_stability`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from .nyquist import (
    _EPS,
    _AxisPoly,
    _fr,
    _is_zero,
    _pmul,
    _pscale,
    _psub,
    _ptrim,
    _real_roots_above,
    _scaled,
    _sign,
    abs2_poly,
    certified_sign_beyond,
)

__all__ = ["DelaySpecVerdict", "certify_delay_spec", "DELAY_SPEC_TYPES"]

#: The weight specs this module certifies (tracking needs plant pairs and a prefilter).
DELAY_SPEC_TYPES = ("stability", "output_disturbance", "input_disturbance", "control_effort")

_QUANTITY = {"stability": "|L/(1+L)|", "output_disturbance": "|1/(1+L)|",
             "input_disturbance": "|P/(1+L)|", "control_effort": "|C/(1+L)|"}


@dataclass(frozen=True)
class DelaySpecVerdict:
    """One weight spec of one loop with a dead time over the whole frequency axis.

    Attributes
    ----------
    status : str
        ``passed`` (proved on ``span``), ``failed`` (a counterexample) or
        ``inconclusive`` (the budget ran out; ``bound`` is the best bound).
    spec_type : str
    quantity : str
        e.g. ``|L/(1+L)|``.
    omega : float
        rad/s: the counterexample (failed) or the largest evaluated ``value/limit``.
    value, limit : float
        ``|quantity|`` and ``|W|`` at ``omega`` (plain ratios).
    bound : float
        Certified upper bound of ``|quantity| / |W|`` over the part of the
        span that was closed (``<= 1`` when passed); inf when none.
    span : tuple of float
        rad/s, ``(0, inf)``: the axis the verdict covers.
    w_tail : float
        rad/s, ``Omega``: subdivision below, tail bound above.
    eps : float
        ``|R| <= eps`` above ``w_tail``.
    intervals : int
        Intervals evaluated by the branch and bound.
    elapsed_s : float
    method : str
    """

    status: str
    spec_type: str
    quantity: str
    omega: float
    value: float
    limit: float
    bound: float
    span: tuple
    w_tail: float
    eps: float
    intervals: int
    elapsed_s: float
    method: str

    @property
    def passed(self) -> bool:
        return self.status == "passed"

    @property
    def margin_db(self) -> float:
        """``20 log10(limit / value)`` at ``omega``."""
        return 20.0 * math.log10(self.limit / self.value) if self.value > 0 and self.limit > 0 else math.inf

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["span"] = list(self.span)
        d["margin_db"] = self.margin_db
        return d


def _polys(plant, controller, spec_type):
    Np, Dp = _fr(plant.num), _fr(plant.den)
    Nc, Dc = _fr(controller.num), _fr(controller.den)
    N, D = _pmul(Nc, Np), _pmul(Dc, Dp)
    X = {"stability": N, "output_disturbance": D, "input_disturbance": _pmul(Np, Dc),
         "control_effort": _pmul(Nc, Dp)}[spec_type]
    tail = {"stability": (N, D), "output_disturbance": ([Fraction(1)], [Fraction(1)]),
            "input_disturbance": (Np, Dp), "control_effort": (Nc, Dc)}[spec_type]
    return N, D, X, tail


def _strip_common_s(a, b):
    """Cancel the common power of ``s`` of two exact polynomials (roots at 0 shared by the ratio)."""
    a, b = _ptrim(a), _ptrim(b)
    while len(a) > 1 and len(b) > 1 and a[-1] == 0 and b[-1] == 0:
        a, b = a[:-1], b[:-1]
    return a, b


def _nonneg_beyond(p, X) -> bool:
    """Exact: ``p(x) > 0`` for every ``x >= X``."""
    p = _ptrim(p)
    if _is_zero(p):
        return False
    return _sign(_peval_frac(p, X)) > 0 and _real_roots_above(p, X) == 0


def _peval_frac(p, x):
    v = Fraction(0)
    for c in p:
        v = v * x + c
    return v


def _negative_point_beyond(p, X):
    """An ``x >= X`` with exact ``p(x) < 0`` (sampled between the float roots), or None."""
    p = _ptrim(p)
    with np.errstate(all="ignore"):
        r = np.roots(np.array([float(c) for c in p])) if len(p) > 1 else np.zeros(0)
    real = np.sort(r.real[(np.abs(r.imag) <= 1e-6 * np.maximum(1, np.abs(r))) & (r.real > float(X))])
    cands = [float(X)]
    pts = np.concatenate([[float(X)], real, [max(float(X), real.max() if real.size else 0.0) * 2 + 1]])
    cands += list(0.5 * (pts[1:] + pts[:-1])) + [float(pts[-1])]
    for x in cands:
        if _peval_frac(p, Fraction(x)) < 0:
            return x
    return None


class _Ratio:
    """Certified bounds of ``rho(v) = |X Wd| / (|Wn| |D + N e^{-j v tau_s}|)`` on scaled intervals."""

    def __init__(self, D, N, XWd, Wn, sigma, tau):
        big = max(float(np.abs(_scaled(D, sigma)).max()), 1e-300)
        self.TD = _AxisPoly(_scaled(D, sigma) / big)
        self.TN = _AxisPoly(_scaled(N, sigma) / big)
        bx = max(float(np.abs(_scaled(XWd, sigma)).max()), 1e-300)
        bw = max(float(np.abs(_scaled(Wn, sigma)).max()), 1e-300)
        self.TX = _AxisPoly(_scaled(XWd, sigma) / bx)
        self.TW = _AxisPoly(_scaled(Wn, sigma) / bw)
        self.k = bx / (bw * big)
        self.tau_s = float(tau * sigma)

    def value(self, v):
        v = np.atleast_1d(np.asarray(v, dtype=float))
        q = self.TD.value(v) + self.TN.value(v) * np.exp(-1j * self.tau_s * v)
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.k * np.abs(self.TX.value(v)) / (np.abs(self.TW.value(v)) * np.abs(q))

    def bounds(self, c, r):
        D0, dD, eD = self.TD.at(c, r)
        N0, dN, eN = self.TN.at(c, r)
        X0, dX, eX = self.TX.at(c, r)
        W0, dW, eW = self.TW.at(c, r)
        q = D0 + N0 * np.exp(-1j * self.tau_s * c)
        var_q = dD + dN + np.abs(N0) * np.minimum(2.0, r * self.tau_s) + eD + eN \
            + 8 * _EPS * np.abs(N0) * (1 + self.tau_s * c)
        lo_q = np.abs(q) - var_q
        lo_w = np.abs(W0) - dW - eW
        hi_x = np.abs(X0) + dX + eX
        with np.errstate(divide="ignore", invalid="ignore"):
            val = self.k * np.abs(X0) / (np.abs(W0) * np.abs(q))
            ub = np.where((lo_q > 0) & (lo_w > 0), self.k * hi_x / (lo_w * lo_q), np.inf)
        return np.nan_to_num(val, nan=np.inf), ub


def certify_delay_spec(plant_rational, controller_rational, spec_type: str, weight_rational, *,
                       budget_s: float = 10.0, eps: float = 0.05, max_intervals: int = 5_000_000
                       ) -> DelaySpecVerdict:
    """Decide ``|quantity(j w)| <= |W(j w)|`` for every ``w >= 0`` of one loop with a dead time.

    Parameters
    ----------
    plant_rational, controller_rational : qft.expr.Rational
        ``.num``, ``.den`` (highest power first) and ``.delay`` (s) of the
        plant and the controller; the loop must be proper, and strictly proper
        or with ``|R(j inf)| < eps`` for the tail.
    spec_type : str
        One of :data:`DELAY_SPEC_TYPES`.
    weight_rational : qft.expr.Rational
        The weight ``W`` (only its magnitude counts; a dead time in it is ignored).
    budget_s : float
        Wall-time budget in s of the branch and bound; past it the verdict is
        ``inconclusive`` with the best bound.
    eps : float
        Tail level: above ``Omega``, ``|R| <= eps`` (shrunk when the tail
        inequality fails).

    Returns
    -------
    DelaySpecVerdict

    Example
    -------
    >>> from qft.expr import Rational
    >>> P = Rational(np.array([1.0]), np.array([1.0, 1.0]), 0.1)     # e^{-0.1 s}/(s + 1)
    >>> v = certify_delay_spec(P, Rational.const(1.0), "stability", Rational.const(1.0))
    >>> v.status, v.span
    ('passed', (0.0, inf))
    """
    t0 = time.perf_counter()
    if spec_type not in DELAY_SPEC_TYPES:
        raise ValueError(f"spec_type = {spec_type!r}; valid choices: {', '.join(DELAY_SPEC_TYPES)} "
                         "(tracking needs plant pairs: not certified here)")
    if not (0 < eps < 0.5):
        raise ValueError(f"eps = {eps!r}: must lie in (0, 0.5)")
    tau = float(plant_rational.delay) + float(controller_rational.delay)
    N, D, X, (Tn, Td) = _polys(plant_rational, controller_rational, spec_type)
    Wn, Wd = _fr(weight_rational.num), _fr(weight_rational.den)
    if _is_zero(Wn):
        raise ValueError("the weight is zero")
    if len(N) > len(D):
        raise ValueError("the loop is improper (deg num > deg den)")
    XWd, Wn_r = _strip_common_s(_pmul(X, Wd), Wn)
    quantity = _QUANTITY[spec_type]
    span = (0.0, math.inf)

    def verdict(status, omega, bound, w_tail, eps_used, intervals, method):
        value, limit = _point(omega)
        return DelaySpecVerdict(status, spec_type, quantity, float(omega), value, limit, float(bound), span,
                                float(w_tail), float(eps_used), int(intervals), time.perf_counter() - t0, method)

    fN, fD, fX = ([float(c) for c in poly] for poly in (N, D, X))
    fWn, fWd = [float(c) for c in Wn], [float(c) for c in Wd]

    def _point(omega):
        # the polynomial form |X| / |D + N e^{-j w tau}|: finite at an integrator's w = 0
        s = 1j * omega
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            q = np.polyval(fD, s) + np.polyval(fN, s) * np.exp(-s * tau)
            value = float(abs(np.polyval(fX, s)) / abs(q))
            limit = float(abs(np.polyval(fWn, s)) / abs(np.polyval(fWd, s)))
        return value, limit

    # ---- the tail: |R| <= eps beyond Omega, then a polynomial inequality per spec
    aN, aD = abs2_poly(N), abs2_poly(D)
    aWn, aWd = abs2_poly(Wn), abs2_poly(Wd)
    aTn, aTd = abs2_poly(Tn), abs2_poly(Td)
    X_tail, eps_used, tail_ok = None, eps, False
    for _ in range(4):
        e2 = Fraction(eps_used) ** 2
        g = _psub(_pscale(aD, e2), aN)                    # eps^2 |D|^2 - |N|^2 > 0 beyond X
        if _sign(g[0]) <= 0:
            eps_used /= 4
            continue
        X_tail = certified_sign_beyond(g)
        k2 = (1 - Fraction(eps_used)) ** 2
        tail_poly = _psub(_pscale(_pmul(aWn, aTd), k2), _pmul(aTn, aWd))
        if _nonneg_beyond(tail_poly, X_tail):
            tail_ok = True
            break
        # a certain violation in the tail: the lower bound 1/(1 + eps) also exceeds the weight
        k2_lo = (1 + Fraction(eps_used)) ** 2
        lo_poly = _psub(_pscale(_pmul(aWn, aTd), k2_lo), _pmul(aTn, aWd))
        x_bad = _negative_point_beyond(lo_poly, X_tail)
        if x_bad is not None:
            w_bad = math.sqrt(x_bad)
            value, limit = _point(w_bad)
            if value > limit * (1 + 1e-9):
                return verdict("failed", w_bad, math.inf, math.sqrt(float(X_tail)), eps_used, 0,
                               f"tail counterexample: |R| <= {eps_used:g} above Omega and the lower tail "
                               f"bound exceeds |W| at omega = {w_bad:.6g} rad/s")
        eps_used /= 4
    if X_tail is None:
        return verdict("inconclusive", 0.0, math.inf, math.inf, eps_used, 0,
                       "no tail: |N/D| does not fall below eps at high frequency (not strictly proper)")
    omega_tail = math.sqrt(float(X_tail)) if X_tail > 0 else 0.0
    sigma = Fraction(omega_tail) if omega_tail > 0 else Fraction(1)
    rho = _Ratio(D, N, XWd, Wn_r, sigma, tau)
    tail_text = (f"tail above Omega = {omega_tail:.6g} rad/s by |R| <= {eps_used:g} (exact polynomial check)"
                 if tail_ok else f"tail above Omega = {omega_tail:.6g} rad/s NOT closed (|R| <= {eps_used:g} "
                                 "bound too loose for the weight)")
    # ---- branch and bound on [0, Omega] (scaled v = w / sigma in [0, 1])
    deadline = t0 + budget_s
    edges = np.union1d(np.linspace(0.0, 1.0, 257), np.geomspace(1e-6, 1.0, 257))
    lo, hi = edges[:-1], edges[1:]
    best_v, best_val = 0.0, -math.inf
    proved_ub = 0.0
    evals = 0
    while lo.size:
        if time.perf_counter() > deadline or evals > max_intervals:
            c = 0.5 * (lo + hi)
            _, ub = rho.bounds(c, 0.5 * (hi - lo))
            bound = max(proved_ub, float(ub.max()))
            return verdict("inconclusive", best_v * float(sigma), bound, omega_tail, eps_used, evals,
                           f"branch and bound on [0, Omega] stopped by the budget ({budget_s:g} s) with "
                           f"{lo.size} open intervals; {tail_text}")
        evals += lo.size
        c = 0.5 * (lo + hi)
        r = 0.5 * (hi - lo)
        val, ub = rho.bounds(c, r)
        i = int(np.argmax(val))
        if val[i] > best_val:
            best_v, best_val = float(c[i]), float(val[i])
        if best_val > 1 + 1e-9:
            w_peak = _refine_peak(rho, best_v, float(r[i]) * 4) * float(sigma)
            return verdict("failed", w_peak, math.inf, omega_tail, eps_used, evals,
                           f"counterexample by branch and bound on [0, Omega] (exact dead time), refined to "
                           f"the local peak; {tail_text}")
        done = ub <= 1.0
        if np.any(done):
            proved_ub = max(proved_ub, float(ub[done].max()))
        bad = ~done
        tiny = bad & (r <= 8 * _EPS * np.maximum(c, 1e-300))
        if np.any(tiny):
            return verdict("inconclusive", best_v * float(sigma), math.inf, omega_tail, eps_used, evals,
                           f"interval width underflow at omega = {float(c[tiny][0]) * float(sigma):.12g} rad/s "
                           f"(the quantity touches the weight); {tail_text}")
        mid = c[bad]
        lo, hi = np.concatenate([lo[bad], mid]), np.concatenate([mid, hi[bad]])
    if not tail_ok:
        return verdict("inconclusive", best_v * float(sigma), math.inf, omega_tail, eps_used, evals,
                       f"[0, Omega] proved (bound {proved_ub:.6g}); {tail_text}")
    v_peak = _refine_peak(rho, best_v, 1.0 / 256)
    return verdict("passed", v_peak * float(sigma), proved_ub, omega_tail, eps_used, evals,
                   f"certified bound {proved_ub:.6g} of |quantity|/|W| on [0, Omega] by branch and bound "
                   f"(Taylor majorants, exact dead time); {tail_text}")


def _refine_peak(rho, v0, width):
    """Local maximum of ``rho`` near ``v0`` (bounded scalar search; the evaluated point only)."""
    from scipy.optimize import minimize_scalar

    a, b = max(0.0, v0 - width), min(1.0, v0 + width)
    if b <= a:
        return v0
    res = minimize_scalar(lambda v: -float(rho.value(v)[0]), bounds=(a, b), method="bounded",
                          options={"xatol": 1e-13 * max(1.0, abs(v0))})
    return float(res.x) if -res.fun >= float(rho.value(v0)[0]) else v0
