"""Rigorous bounds of the tracking corridor ``TL <= |F T| <= TU`` over parameter sub-boxes, as polynomials in ``w^2``.

The disc enclosures of :mod:`qft.certify.box` bound ``|F T| / |TU|`` by
evaluating ``T = 1/(1 + 1/L)`` on a region; where the corridor closes
(``|TL| = |F T| = |TU| = 1`` at ``w = 0`` for an integrating loop and a
prefilter with ``F(0) = 1``) the true margin tends to 0 like ``w^2`` while
the enclosure's overestimate does not, so no region near the low end of the
band is ever proved.  Here the two sides are polynomial inequalities with
the cancellation done *symbolically*:

With ``L = Nc Np / (Dc Dp)``, ``N = Nc Np``, ``M = Dc Dp`` and ``D = N + M``,
``|F T|^2 = |Fn|^2 |N|^2 / (|Fd|^2 |D|^2)``, and

- upper side: ``G_U = A |D|^2 - B |N|^2 >= 0`` with ``A = |TUn|^2 |Fd|^2``,
  ``B = |TUd|^2 |Fn|^2``;
- lower side: ``G_L = B' |N|^2 - A' |D|^2 >= 0`` with ``A' = |TLn|^2 |Fd|^2``,
  ``B' = |TLd|^2 |Fn|^2``;

both written as ``(A - B) |N|^2 + A (|D|^2 - |N|^2)`` (and the mirror), where
``|D|^2 - |N|^2 = E_M (2 E_N + E_M) + x O_M (2 O_N + O_M)`` for the even and
odd parts ``p(j w) = E_p(x) + j w O_p(x)``, ``x = w^2``.  ``A - B`` is
parameter-free and computed coefficient by coefficient, so its constant term
is zero to rounding when the corridor closes at DC, and ``M`` carries the
loop's integrators, so ``|D|^2 - |N|^2`` starts at a high power of ``x``:
near ``w = 0`` the parameter-dependent part is suppressed by powers of
``x`` instead of swamping the ``x^1`` margin.

Every coefficient is an interval over the sub-box (batched
:class:`qft.certify.interval.IntervalPoly`, outward rounded), and a
polynomial is bounded on ``[a, b]`` (``a >= 0``) term by term (``x^k`` is
monotone there) with a summation error bound.  The result is an upper bound
of ``max(|F T|/|TU|, |TL|/|F T|)`` on each region: the same quantity as
:meth:`qft.certify.box._Model.upper_ratio`, so the branch and bound takes
the smaller of the two bounds.

A dead time ``exp(-tau s)`` in the plant or the controller (``tau`` enclosed
over the sub-box, :class:`qft.certify.interval.IntervalRational`) enters as
``T = N / (N + M e^{j w tau})``, so ``|D|^2 - |N|^2 = 2 (Pr cos(w tau) -
w Pi sin(w tau)) + |M|^2`` with ``Pr = E_N E_M + x O_N O_M`` and
``Pi = E_N O_M - O_N E_M``: the polynomials are bounded on the region first,
then combined in interval arithmetic with enclosures of ``cos`` and ``sin``
of ``w tau``.  At DC the delay terms are as small as the delay-free ones
(``w sin(w tau) = O(x)`` multiplies ``Pi``), so a closing corridor is still
proved.  The prefilter and the corridor must be delay-free.
"""

from __future__ import annotations

import numpy as np

from .interval import IntervalPoly, UnsupportedExpressionError, rational_enclosure

__all__ = ["CorridorBound"]

_EPS = np.finfo(float).eps
_X = IntervalPoly(np.array([0.0, 1.0]), np.array([0.0, 1.0]))


def _even_odd(p: IntervalPoly) -> tuple[IntervalPoly, IntervalPoly]:
    """``p(j w) = E(x) + j w O(x)`` with ``x = w^2``: the interval polynomials ``E`` and ``O`` in ``x``."""
    lo, hi = p.lo, p.hi

    def part(start):
        idx = np.arange(start, lo.shape[0], 2)
        if idx.size == 0:
            z = np.zeros((1,) + lo.shape[1:])
            return IntervalPoly(z, z.copy())
        neg = ((idx - start) // 2) % 2 == 1          # (j w)^k = (-1)^(k//2) (j w)^(k mod 2) x^(k//2)
        shape = (-1,) + (1,) * (lo.ndim - 1)
        n = neg.reshape(shape)
        return IntervalPoly(np.where(n, -hi[idx], lo[idx]), np.where(n, -lo[idx], hi[idx]))

    return part(0), part(1)


def _sq(p: IntervalPoly) -> IntervalPoly:
    """``|p(j w)|^2 = E^2 + x O^2`` as an interval polynomial in ``x``."""
    e, o = _even_odd(p)
    return e * e + _X * (o * o)


def _bounds(p: IntervalPoly, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigorous ``(lower, upper)`` of ``p(x)`` for ``x`` in ``[a, b]``, ``0 <= a <= b`` (batch ``(N,)``)."""
    k = p.lo.shape[0]
    lo = p.lo.reshape(k, -1)
    hi = p.hi.reshape(k, -1)
    powers = np.arange(k)[:, None]
    with np.errstate(over="ignore", invalid="ignore"):
        ak = a[None, :] ** powers * (1 - (powers + 2) * _EPS)          # x^k >= ak on [a, b]
        bk = b[None, :] ** powers * (1 + (powers + 2) * _EPS)          # x^k <= bk
        ak = np.maximum(ak, 0.0)
        t_lo = np.minimum(lo * ak, lo * bk)
        t_hi = np.maximum(hi * ak, hi * bk)
        t_lo = np.where(np.isnan(t_lo), -np.inf, t_lo)
        t_hi = np.where(np.isnan(t_hi), np.inf, t_hi)
        # each product is off by at most one rounding, the sum by k roundings of partial sums
        slack = (k + 2) * _EPS
        s_lo = t_lo.sum(axis=0) - slack * np.abs(t_lo).sum(axis=0)
        s_hi = t_hi.sum(axis=0) + slack * np.abs(t_hi).sum(axis=0)
    return np.nextafter(s_lo, -np.inf), np.nextafter(s_hi, np.inf)


class CorridorBound:
    """Upper bounds of ``max(|F T|/|TU|, |TL|/|F T|)`` over (parameter box x frequency) regions.

    Parameters
    ----------
    plant : qft.plant.Plant
        The uncertain plant (its expression is enclosed over each sub-box).
    controller, prefilter, upper, lower : qft.expr.Expression
        Parameter-free expressions: ``C``, ``F``, ``TU`` and ``TL``.

    Raises
    ------
    qft.certify.interval.UnsupportedExpressionError
        An expression the enclosure does not cover, or a dead time.
    """

    def __init__(self, plant, controller, prefilter, upper, lower):
        self.plant = plant
        self.names = plant.names
        c = rational_enclosure(controller, {})
        f = rational_enclosure(prefilter, {})
        tu = rational_enclosure(upper, {})
        tl = rational_enclosure(lower, {})
        if f.delay or tu.delay or tl.delay:
            raise UnsupportedExpressionError("a dead time in the prefilter or the corridor is not modelled")
        if c.tau is None or rational_enclosure(plant.expression, _box(plant)).tau is None:
            raise UnsupportedExpressionError("an exp() that is not a dead time exp(-tau s)")
        self.c_tau = c.tau
        self.nc, self.dc = c.num, c.den
        fn2, fd2 = _sq(f.num), _sq(f.den)
        self.a_up = _sq(tu.num) * fd2            # A  = |TUn|^2 |Fd|^2
        self.b_up = _sq(tu.den) * fn2            # B  = |TUd|^2 |Fn|^2
        self.a_lo = _sq(tl.num) * fd2            # A' = |TLn|^2 |Fd|^2
        self.b_lo = _sq(tl.den) * fn2            # B' = |TLd|^2 |Fn|^2
        self.d_up = self.a_up - self.b_up
        self.d_lo = self.b_lo - self.a_lo

    def upper_ratio(self, plo, phi, wlo, whi) -> np.ndarray:
        """Upper bounds of the corridor ratio on regions: parameter boxes ``(N, n)`` x ``[wlo, whi]`` ``(N,)``."""
        box = {n: (plo[:, i], phi[:, i]) for i, n in enumerate(self.names)}
        with np.errstate(all="ignore"):
            r = rational_enclosure(self.plant.expression, box)
            n_ = self.nc * r.num
            m_ = self.dc * r.den
            en, on = _even_odd(n_)
            em, om = _even_odd(m_)
            two = IntervalPoly.const(2.0)
            n2 = en * en + _X * (on * on)                                   # |N|^2
            a = np.maximum(np.asarray(wlo, float), 0.0) ** 2 * (1 - 2 * _EPS)
            b = np.asarray(whi, float) ** 2 * (1 + 2 * _EPS)
            if r.tau is None:           # the form was checked at construction; a sub-box cannot change it
                raise UnsupportedExpressionError("an exp() that is not a dead time exp(-tau s)")
            tau_lo = np.asarray(r.tau[0]) + self.c_tau[0]
            tau_hi = np.asarray(r.tau[1]) + self.c_tau[1]
            tau_lo = np.where(tau_lo == 0, 0.0, np.nextafter(tau_lo, -np.inf))
            tau_hi = np.where(tau_hi == 0, 0.0, np.nextafter(tau_hi, np.inf))
            if not (np.any(tau_lo != 0) or np.any(tau_hi != 0)):
                dd = em * (two * en + em) + _X * (om * (two * on + om))    # |D|^2 - |N|^2
                g_up = self.d_up * n2 + self.a_up * dd                      # A|D|^2 - B|N|^2
                g_lo = self.d_lo * n2 - self.a_lo * dd                      # B'|N|^2 - A'|D|^2
            else:
                # |D|^2 - |N|^2 = 2 (Pr cos(w tau) - w Pi sin(w tau)) + |M|^2 (module docstring)
                pr = _bounds(en * em + _X * (on * om), a, b)
                pi = _bounds(en * om - on * em, a, b)
                m2 = _bounds(em * em + _X * (om * om), a, b)
                theta = (np.asarray(wlo, float) * tau_lo * (1 - 4 * _EPS), np.asarray(whi, float) * tau_hi
                         * (1 + 4 * _EPS))
                cos, sin = _cos(*theta), _sin(*theta)
                w = (np.asarray(wlo, float), np.asarray(whi, float))
                t1 = _imul(pr, cos)
                t2 = _imul(_imul(w, pi), sin)
                dd_iv = _iadd(_iadd(_iscale(2.0, t1), _iscale(-2.0, t2)), m2)
                g_up = _iadd(_bounds(self.d_up * n2, a, b), _imul(_bounds(self.a_up, a, b), dd_iv))
                g_lo = _iadd(_bounds(self.d_lo * n2, a, b), _iscale(-1.0, _imul(_bounds(self.a_lo, a, b), dd_iv)))
            s_up = self.b_up * n2                                           # B|N|^2 > 0
            s_lo = self.b_lo * n2                                           # B'|N|^2 > 0
            over = _ratio(g_up, s_up, a, b, plus=True)
            under = _ratio(g_lo, s_lo, a, b, plus=False)
        return np.maximum(over, under)


def _ratio(g, s: IntervalPoly, a, b, plus: bool) -> np.ndarray:
    """An upper bound of ``sqrt(1 - g/(s + g))`` or ``sqrt(1 + ...)`` from ``g`` and ``s`` on ``[a, b]``.

    Upper side: ratio^2 = B|N|^2 / (A|D|^2) = s / (s + g) with ``g = G_U``,
    ``s = B|N|^2``.  Lower side: ratio^2 = A'|D|^2 / (B'|N|^2) = (s - g) / s
    with ``g = G_L``, ``s = B'|N|^2``.
    """
    g_lo, _ = g if isinstance(g, tuple) else _bounds(g, a, b)
    s_lo, s_hi = _bounds(s, a, b)
    g_lo = g_lo.reshape(np.shape(a))
    s_lo, s_hi = s_lo.reshape(np.shape(a)), s_hi.reshape(np.shape(a))
    with np.errstate(all="ignore"):
        if plus:
            # s/(s + g) is decreasing in g and increasing in s when g >= 0; for g < 0 use s_lo
            den = np.where(g_lo >= 0, s_hi + g_lo, s_lo + g_lo)
            num = np.where(g_lo >= 0, s_hi, s_lo)
            r2 = np.where(den > 0, num / den, np.inf)
        else:
            # (s - g)/s = 1 - g/s: for g >= 0 at most 1 - g/s_hi, for g < 0 at most 1 + |g|/s_lo
            r2 = np.where(g_lo >= 0, 1.0 - g_lo / s_hi, np.where(s_lo > 0, 1.0 - g_lo / s_lo, np.inf))
        r2 = np.where(np.isnan(r2), np.inf, r2)
        out = np.sqrt(np.maximum(r2, 0.0)) * (1 + 8 * _EPS)
    return np.where(np.isfinite(out), out, np.inf)


# --- interval numbers (lo, hi) of arrays, outward rounded ----------------------------------
def _out(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    lo = np.nextafter(lo - 2 * _EPS * np.abs(lo), -np.inf)
    hi = np.nextafter(hi + 2 * _EPS * np.abs(hi), np.inf)
    return np.where(np.isnan(lo), -np.inf, lo), np.where(np.isnan(hi), np.inf, hi)


def _iadd(x, y):
    with np.errstate(all="ignore"):
        return _out(x[0] + y[0], x[1] + y[1])


def _iscale(c: float, x):
    return _out(c * x[0], c * x[1]) if c >= 0 else _out(c * x[1], c * x[0])


def _imul(x, y):
    with np.errstate(all="ignore"):
        p = np.array([x[0] * y[0], x[0] * y[1], x[1] * y[0], x[1] * y[1]])
    p = np.where(np.isnan(p), 0.0, p)           # 0 * inf at an end point
    return _out(p.min(axis=0), p.max(axis=0))


def _cos(lo, hi):
    """``cos`` over ``[lo, hi]`` (``0 <= lo <= hi``): end values, and -1 / +1 where a multiple of pi lies inside."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c_lo, c_hi = np.cos(lo), np.cos(hi)
    mn, mx = np.minimum(c_lo, c_hi), np.maximum(c_lo, c_hi)
    # k pi inside (lo, hi): k odd gives -1, k even +1 (a margin covers the rounding of pi)
    k_lo = np.floor(lo / np.pi * (1 - 4 * _EPS)) + 1
    k_hi = np.ceil(hi / np.pi * (1 + 4 * _EPS)) - 1
    has = k_hi >= k_lo
    has_odd = has & ((k_hi - k_lo >= 1) | (k_lo % 2 == 1))
    has_even = has & ((k_hi - k_lo >= 1) | (k_lo % 2 == 0))
    mn = np.where(has_odd, -1.0, mn - 4 * _EPS * (1 + np.abs(lo) + np.abs(hi)))
    mx = np.where(has_even, 1.0, mx + 4 * _EPS * (1 + np.abs(lo) + np.abs(hi)))
    wide = hi - lo >= 2 * np.pi
    return np.where(wide, -1.0, np.maximum(mn, -1.0)), np.where(wide, 1.0, np.minimum(mx, 1.0))


def _sin(lo, hi):
    """``sin`` over ``[lo, hi]``, as ``cos`` of the shifted interval (the shift's rounding is in the margin)."""
    shift = np.pi / 2
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    a = (lo - shift) - 4 * _EPS * (1 + np.abs(lo))
    b = (hi - shift) + 4 * _EPS * (1 + np.abs(hi))
    # cos is even: for a < 0 use |.| (cos(t) on [a, b] with a < 0 <= b contains cos(0) = 1)
    neg = b < 0
    lo2, hi2 = np.where(neg, -b, np.maximum(a, 0.0)), np.where(neg, -a, b)
    mn, mx = _cos(lo2, hi2)
    straddle = (a < 0) & (b >= 0)
    c_a = np.cos(-a)
    mn = np.where(straddle, np.minimum(mn, c_a - 4 * _EPS * (1 + np.abs(a))), mn)
    return np.maximum(mn, -1.0), np.where(straddle, 1.0, mx)


def _box(plant) -> dict:
    return {p.name: (float(min(p.lo, p.hi)), float(max(p.lo, p.hi))) for p in plant.parameters}
