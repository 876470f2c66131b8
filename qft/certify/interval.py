"""Complex disc arithmetic and enclosures of a qft expression over a parameter box.

A :class:`Disc` is a batch of closed discs ``{z : |z - centre| <= radius}`` in
the complex plane (``centre`` complex, ``radius`` float, arrays of one shape).
Discs are the circular complex intervals of Gargantini and Henrici: sums are
exact, the inverse of a disc that excludes 0 is exactly a disc, and products
do not suffer the wrapping of rectangles under rotation (``s = j w`` rotates
every factor of a transfer function).  A real interval ``[lo, hi]`` is the
disc of centre ``(lo + hi)/2`` and radius ``(hi - lo)/2``.

Rounding
--------
Every operation computes the centre in floating point and adds a bound of
that rounding error to the radius; every radius is then inflated by a few
units in the last place and rounded up with :func:`numpy.nextafter`, so a
disc always contains the exact set (outward rounding).  A radius that is
``inf`` (or a NaN produced by ``inf * 0``) is an unbounded enclosure: the
whole plane, inconclusive.  Division by a disc that holds 0 is unbounded.

Enclosures of expressions
-------------------------
:func:`enclose` evaluates the AST of a :class:`qft.expr.Expression`
(``_Num, _Name, _Neg, _Bin, _Chain, _Exp``) with parameters in a box
``{name: (lo, hi)}`` and ``s = j [w_lo, w_hi]``.  Its ``invert`` flag pushes
a reciprocal down through products, quotients, powers, signs and ``exp``
(``1/(a*b/c) = (1/a)(1/b) c``), so ``1/P`` of ``1/(Iyy*s^2*(km*s + 1))`` is
evaluated as the product ``Iyy*s^2*(km*s + 1)`` without any division: that
is how the closed-loop quantities (``1 + 1/L`` and ``1/P + C``) are enclosed
tightly.

:func:`rational_enclosure` turns the AST into numerator and denominator
polynomials in ``s`` with interval coefficients over the box (the same
construction as :meth:`qft.expr.Expression.rational`, so the characteristic
polynomial is the checker's), and :func:`power_law` bounds the magnitude of
such a rational function by ``c w^q`` on a frequency tail ``[Omega, inf)``
or ``(0, omega0]``.

Example
-------
>>> from qft.expr import Expression
>>> P = Expression.parse("1/(Iyy*s^2*(km*s + 1))")
>>> d = enclose(P, {"Iyy": (0.01, 0.015), "km": (0.075, 0.125)}, (9.0, 11.0))
>>> z = complex(P.evaluate(1j * 10.0, {"Iyy": 0.012, "km": 0.1}))
>>> bool(d.contains(z))
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..expr import Expression, _Bin, _Chain, _Exp, _Name, _Neg, _Num

__all__ = ["Disc", "enclose", "IntervalPoly", "IntervalRational", "rational_enclosure", "power_law",
           "PowerLaw", "UnsupportedExpressionError"]

_EPS = np.finfo(float).eps          # 2^-52: twice the unit roundoff
#: relative inflation of every computed radius: covers the few roundings of a
#: radius formula of non-negative terms (each at most half an ulp)
_GROW = 1.0 + 16.0 * _EPS
_INF = math.inf


class UnsupportedExpressionError(ValueError):
    """The expression uses a construct the enclosure does not cover (a non-integer or symbolic power)."""


def _up(x):
    """``x`` inflated by a few ulps and rounded up (non-negative radii)."""
    with np.errstate(invalid="ignore", over="ignore"):
        out = np.nextafter(np.asarray(x, dtype=float) * _GROW, _INF)
    return np.where(np.isnan(out), _INF, out)


def _down(x):
    """``x`` deflated by a few ulps and rounded down (for lower bounds of positive quantities)."""
    with np.errstate(invalid="ignore", over="ignore"):
        x = np.asarray(x, dtype=float)
        out = np.nextafter(np.where(x > 0, x / _GROW, x * _GROW), -_INF)
    return np.where(np.isnan(out), -_INF, out)


@dataclass(frozen=True)
class Disc:
    """A batch of closed complex discs ``|z - centre| <= radius`` (arrays broadcast together).

    Parameters
    ----------
    centre : np.ndarray
        Complex centres.
    radius : np.ndarray
        Radii (>= 0; ``inf`` means unbounded).
    """

    centre: np.ndarray
    radius: np.ndarray

    # -- constructors ---------------------------------------------------
    @classmethod
    def point(cls, value) -> Disc:
        """The exact number(s) ``value`` (radius 0)."""
        c = np.asarray(value, dtype=complex)
        return cls(c, np.zeros(c.shape))

    @classmethod
    def real_interval(cls, lo, hi) -> Disc:
        """The real interval ``[lo, hi]`` as a disc (contains the whole segment)."""
        lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        c = 0.5 * lo + 0.5 * hi
        with np.errstate(invalid="ignore", over="ignore"):
            r = np.maximum(np.nextafter(hi - c, _INF), np.nextafter(c - lo, _INF))
        return cls(c.astype(complex), _up(np.maximum(r, 0.0)))

    @classmethod
    def imag_interval(cls, lo, hi) -> Disc:
        """``j [lo, hi]`` (e.g. ``s = j w`` for ``w`` in ``[lo, hi]`` rad/s)."""
        d = cls.real_interval(lo, hi)
        return cls(1j * d.centre, d.radius)

    # -- queries ----------------------------------------------------------
    @property
    def bounded(self) -> np.ndarray:
        return np.isfinite(self.radius) & np.isfinite(self.centre.real) & np.isfinite(self.centre.imag)

    def abs_upper(self) -> np.ndarray:
        """Upper bound of ``|z|`` over each disc (``inf`` when unbounded)."""
        with np.errstate(invalid="ignore", over="ignore"):
            out = _up(np.abs(self.centre) * (1 + 2 * _EPS) + self.radius)
        return np.where(self.bounded, out, _INF)

    def abs_lower(self) -> np.ndarray:
        """Lower bound of ``|z|`` over each disc (0 when the disc holds 0 or is unbounded)."""
        with np.errstate(invalid="ignore", over="ignore"):
            out = _down(np.abs(self.centre) * (1 - 2 * _EPS) - self.radius)
        return np.where(self.bounded & (out > 0), out, 0.0)

    def contains(self, z) -> np.ndarray:
        """Does each disc contain the point(s) ``z``?  (For tests.)"""
        with np.errstate(invalid="ignore"):
            return np.abs(np.asarray(z) - self.centre) <= self.radius

    # -- arithmetic ---------------------------------------------------------
    def _norm(self, c, r) -> Disc:
        bad = np.isnan(r) | ~np.isfinite(c.real) | ~np.isfinite(c.imag)
        if np.any(bad):
            c = np.where(bad, 0.0, c)
            r = np.where(bad, _INF, r)
        return Disc(c, r)

    def __neg__(self) -> Disc:
        return Disc(-self.centre, self.radius)

    def __add__(self, other) -> Disc:
        o = _as_disc(other)
        with np.errstate(invalid="ignore", over="ignore"):
            c = self.centre + o.centre
            r = _up((self.radius + o.radius) + _EPS * np.abs(c))
        return self._norm(c, r)

    __radd__ = __add__

    def __sub__(self, other) -> Disc:
        return self + (-_as_disc(other))

    def __rsub__(self, other) -> Disc:
        return _as_disc(other) + (-self)

    def __mul__(self, other) -> Disc:
        o = _as_disc(other)
        with np.errstate(invalid="ignore", over="ignore"):
            a1, a2 = np.abs(self.centre), np.abs(o.centre)
            c = self.centre * o.centre
            # |x y - c1 c2| <= |c1| r2 + |c2| r1 + r1 r2; complex product rounding <= sqrt(5) u |c1||c2|
            r = _up(a1 * o.radius + a2 * self.radius + self.radius * o.radius + 2 * _EPS * a1 * a2)
            r = np.where((self.radius == 0) & (o.radius == 0), _up(2 * _EPS * a1 * a2), r)
        return self._norm(c, r)

    __rmul__ = __mul__

    def inverse(self) -> Disc:
        """``{1/z}``: exactly the disc ``conj(c)/(|c|^2 - r^2)``, radius ``r/(|c|^2 - r^2)``; unbounded if 0 is in."""
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            a = np.abs(self.centre)
            a_lo, a_hi = a * (1 - 2 * _EPS), a * (1 + 2 * _EPS)
            r = self.radius
            ok = self.bounded & (a_lo > r)
            d_lo = _down(_down(a_lo - r) * _down(a_lo + r))
            d_hi = _up(_up(a_hi - r) * _up(a_hi + r))
            d_lo = np.where(ok & (d_lo > 0), d_lo, 1.0)
            d_mid = 0.5 * (d_lo + d_hi)
            c = np.conj(self.centre) / d_mid
            # exact centre conj(c)/d for some d in [d_lo, d_hi]: the spread of that centre,
            # the exact radius r/d <= r/d_lo, and the rounding of the computed centre
            spread = a_hi * (1.0 / d_lo - 1.0 / d_hi)
            rad = _up(r / d_lo + np.abs(spread) + 4 * _EPS * np.abs(c))
        c = np.where(ok, c, 0.0)
        rad = np.where(ok, rad, _INF)
        return self._norm(c, rad)

    def __truediv__(self, other) -> Disc:
        return self * _as_disc(other).inverse()

    def __rtruediv__(self, other) -> Disc:
        return _as_disc(other) * self.inverse()

    def power(self, n: int) -> Disc:
        """``z^n`` for an integer ``n``: centre ``c^n``, radius ``(|c| + r)^n - |c|^n`` (+ rounding)."""
        n = int(n)
        if n == 0:
            return Disc.point(np.ones(np.shape(self.centre)))
        if n < 0:
            return self.power(-n).inverse()
        if n == 1:
            return self
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            a = np.abs(self.centre)
            c = self.centre ** n
            # (a + r)^n - a^n = a^n expm1(n log1p(r/a)), accurate for small r/a; for r >= a the plain
            # (a + r)^n bounds it (no cancellation to avoid, and a^n may underflow while r/a overflows)
            ratio = np.where(a > 0, self.radius / np.where(a > 0, a, 1.0), 0.0)
            small = (a > 0) & (ratio < 1.0)
            grow = np.where(small, a ** n * np.expm1(n * np.log1p(np.where(small, ratio, 0.0))),
                            (a + self.radius) ** n)
            r = _up(_up(grow) * (1 + 8 * _EPS) + 4 * n * _EPS * a ** n)
        return self._norm(c, r)

    def exp(self) -> Disc:
        """``{e^z}``: ``e^c e^d`` with ``|d| <= r``, so the disc ``e^c`` with radius ``|e^c| (e^r - 1)``.

        For a dead time ``exp(-tau s)`` (``-tau s`` purely imaginary) this is a
        disc around ``e^{-j w tau}`` (at the centres) that holds the unit-modulus arc.
        """
        with np.errstate(invalid="ignore", over="ignore"):
            c = np.exp(self.centre)
            m = np.abs(c)
            r = _up(m * (1 + 4 * _EPS) * np.expm1(self.radius) * (1 + 4 * _EPS) + 4 * _EPS * m)
        return self._norm(c, r)


def _as_disc(x) -> Disc:
    return x if isinstance(x, Disc) else Disc.point(x)


# --- enclosure of an expression ---------------------------------------------------
def _integer_exponent(node) -> int:
    if isinstance(node, _Num) and node.value == round(node.value):
        return int(node.value)
    if isinstance(node, _Neg) and isinstance(node.arg, _Num) and node.arg.value == round(node.arg.value):
        return -int(node.arg.value)
    raise UnsupportedExpressionError("only constant integer powers are enclosed")


def _enclose(node, env, invert):
    if isinstance(node, _Num):
        if not invert:
            return Disc.point(node.value)
        if node.value == 0:
            return Disc(np.zeros(()), np.full((), _INF))
        return Disc.point(node.value).inverse()      # 1/v with its rounding bounded
    if isinstance(node, _Name):
        d = env[node.name]
        return d.inverse() if invert else d
    if isinstance(node, _Neg):
        return -_enclose(node.arg, env, invert)
    if isinstance(node, _Exp):
        arg = _enclose(node.arg, env, False)
        return (-arg).exp() if invert else arg.exp()
    if isinstance(node, _Bin):
        n = _integer_exponent(node.right)
        if n < 0:
            return _enclose(node.left, env, not invert).power(-n)
        return _enclose(node.left, env, invert).power(n)
    assert isinstance(node, _Chain)
    ops = {op for op, _ in node.rest}
    if ops <= {"*", "/"}:
        out = _enclose(node.first, env, invert)
        for op, sub in node.rest:
            out = out * _enclose(sub, env, invert != (op == "/"))
        return out
    out = _enclose(node.first, env, False)
    for op, sub in node.rest:
        right = _enclose(sub, env, False)
        out = out + right if op == "+" else out - right
    return out.inverse() if invert else out


def box_env(box, omega) -> dict:
    """The discs of a box ``{name: (lo, hi)}`` and of ``s = j omega`` (``omega`` a pair ``(lo, hi)`` or a number)."""
    env = {name: Disc.real_interval(lo, hi) for name, (lo, hi) in box.items()}
    if isinstance(omega, tuple):
        env["s"] = Disc.imag_interval(*omega)
    else:
        env["s"] = Disc.point(1j * np.asarray(omega, dtype=float))
    return env


def enclose(expr: Expression, box, omega, invert: bool = False, env: dict | None = None) -> Disc:
    """Enclosure of ``expr(j w)`` (or of ``1/expr`` with ``invert``) over a parameter box and a frequency interval.

    Parameters
    ----------
    expr : qft.expr.Expression
        A transfer function in ``s`` and the box's names.
    box : dict of str to (lo, hi)
        Parameter ranges (floats or broadcastable arrays: a batch of boxes).
    omega : (float, float) or float or np.ndarray
        The frequency interval ``(w_lo, w_hi)`` in rad/s, or points.
    invert : bool
        Enclose ``1/expr`` (the reciprocal pushed down the tree, see the module notes).
    env : dict, optional
        Ready-made discs (from :func:`box_env`), instead of ``box`` and ``omega``.

    Returns
    -------
    Disc
        A disc containing ``expr(j w, p)`` for every ``p`` in the box and ``w``
        in the interval; radius ``inf`` when a divisor's enclosure holds 0.

    Example
    -------
    >>> d = enclose(Expression.parse("1/(s + 1)"), {}, (1.0, 1.0))
    >>> bool(d.contains(1 / (1j + 1)))
    True
    """
    if env is None:
        env = box_env(box, omega)
    with np.errstate(all="ignore"):
        return _enclose(expr.tree, env, invert)


# --- interval polynomials --------------------------------------------------------
def _mul_iv(a_lo, a_hi, b_lo, b_hi):
    with np.errstate(invalid="ignore", over="ignore"):
        p = np.array([a_lo * b_lo, a_lo * b_hi, a_hi * b_lo, a_hi * b_hi])
    p = np.where(np.isnan(p), 0.0, p)           # 0 * inf = 0 for interval end points
    return _down(p.min(axis=0)), _upr(p.max(axis=0))


def _upr(x):
    """Round a signed value up (outward for an upper end)."""
    with np.errstate(invalid="ignore", over="ignore"):
        x = np.asarray(x, dtype=float)
        out = np.nextafter(np.where(x > 0, x * _GROW, x / _GROW), _INF)
    return np.where(np.isnan(out), _INF, out)


def _pad(a: np.ndarray, n: int, batch: tuple) -> np.ndarray:
    """``a`` (coefficients first) zero-padded to ``n`` coefficients and broadcast to ``batch``."""
    out = np.zeros((n,) + batch)
    out[: a.shape[0]] = a.reshape(a.shape + (1,) * (1 + len(batch) - a.ndim))
    return out


@dataclass(frozen=True)
class IntervalPoly:
    """A polynomial in ``s`` with interval coefficients, **lowest power first** (``lo[k] <= a_k <= hi[k]``).

    ``lo`` and ``hi`` have shape ``(K,)`` or ``(K, N)``: a batch of ``N``
    polynomials (one per parameter sub-box) shares the coefficient axis 0;
    arithmetic broadcasts the batch axes.  The tail and degree helpers
    (:meth:`degree`, :meth:`lowest`, :meth:`excludes_zero`) treat a batch as
    one polynomial whose coefficient is zero only where it is zero for all.
    """

    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def const(cls, lo, hi=None) -> IntervalPoly:
        lo_a = np.asarray(lo, dtype=float)
        hi_a = lo_a if hi is None else np.asarray(hi, dtype=float)
        return cls(lo_a[None, ...].copy(), hi_a[None, ...].copy())

    @property
    def batch(self) -> tuple:
        return tuple(self.lo.shape[1:])

    def trim(self) -> IntervalPoly:
        nonzero = ((self.lo != 0) | (self.hi != 0)).reshape(self.lo.shape[0], -1).any(axis=1)
        nz = np.flatnonzero(nonzero)
        if nz.size == 0:
            return IntervalPoly(np.zeros((1,) + self.batch), np.zeros((1,) + self.batch))
        return IntervalPoly(self.lo[: nz[-1] + 1], self.hi[: nz[-1] + 1])

    def __add__(self, other: IntervalPoly) -> IntervalPoly:
        n = max(self.lo.shape[0], other.lo.shape[0])
        batch = np.broadcast_shapes(self.batch, other.batch)
        lo, hi = _pad(self.lo, n, batch), _pad(self.hi, n, batch)
        lo2, hi2 = _pad(other.lo, n, batch), _pad(other.hi, n, batch)
        with np.errstate(invalid="ignore", over="ignore"):
            s_lo, s_hi = lo + lo2, hi + hi2
        exact = ((lo == 0) & (hi == 0)) | ((lo2 == 0) & (hi2 == 0))     # adding an exact zero is exact
        s_lo = np.where(exact, s_lo, _down(s_lo))
        s_hi = np.where(exact, s_hi, _upr(s_hi))
        return IntervalPoly(s_lo, s_hi).trim()

    def __neg__(self) -> IntervalPoly:
        return IntervalPoly(-self.hi, -self.lo)

    def __sub__(self, other: IntervalPoly) -> IntervalPoly:
        return self + (-other)

    def __mul__(self, other: IntervalPoly) -> IntervalPoly:
        n = self.lo.shape[0] + other.lo.shape[0] - 1
        batch = np.broadcast_shapes(self.batch, other.batch)
        m = other.lo.shape[0]
        o_lo, o_hi = _pad(other.lo, m, batch), _pad(other.hi, m, batch)
        s_lo, s_hi = _pad(self.lo, self.lo.shape[0], batch), _pad(self.hi, self.hi.shape[0], batch)
        o_zero = (o_lo == 0) & (o_hi == 0)
        lo, hi = np.zeros((n,) + batch), np.zeros((n,) + batch)
        for i in range(s_lo.shape[0]):
            a_lo, a_hi = s_lo[i], s_hi[i]
            if not (np.any(a_lo != 0) or np.any(a_hi != 0)):
                continue
            if np.all(a_lo == 1) and np.all(a_hi == 1):
                p_lo, p_hi = o_lo.copy(), o_hi.copy()
            else:
                p_lo, p_hi = _mul_iv(a_lo, a_hi, o_lo, o_hi)
                zero = o_zero | ((a_lo == 0) & (a_hi == 0))
                p_lo, p_hi = np.where(zero, 0.0, p_lo), np.where(zero, 0.0, p_hi)
            seg = slice(i, i + m)
            was_zero = (lo[seg] == 0) & (hi[seg] == 0)
            with np.errstate(invalid="ignore", over="ignore"):
                a, b = lo[seg] + p_lo, hi[seg] + p_hi
            lo[seg] = np.where(was_zero, p_lo, _down(a))
            hi[seg] = np.where(was_zero, p_hi, _upr(b))
        return IntervalPoly(lo, hi).trim()

    @property
    def degree(self) -> int:
        return self.trim().lo.size - 1

    def lowest(self) -> int:
        """Index of the lowest coefficient that is not exactly zero."""
        nonzero = ((self.lo != 0) | (self.hi != 0)).reshape(self.lo.shape[0], -1).any(axis=1)
        nz = np.flatnonzero(nonzero)
        return int(nz[0]) if nz.size else 0

    def abs_max(self) -> np.ndarray:
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    def abs_min(self) -> np.ndarray:
        """Smallest ``|a_k|`` over each coefficient interval (0 if it holds 0)."""
        return np.where((self.lo > 0) | (self.hi < 0), np.minimum(np.abs(self.lo), np.abs(self.hi)), 0.0)

    def excludes_zero(self, k: int) -> bool:
        return bool(np.all(self.lo[k] > 0) or np.all(self.hi[k] < 0))


@dataclass(frozen=True)
class IntervalRational:
    """``num(s)/den(s)`` with interval coefficients; ``delay`` says a unit-modulus ``exp(-tau s)`` factor is present.

    ``tau`` encloses the total dead time, ``(lo, hi)`` in s (arrays over a
    batch), when every ``exp`` argument is ``-tau s`` with a real ``tau``;
    None when some argument has another form (then only ``|exp| = 1`` is known).
    """

    num: IntervalPoly
    den: IntervalPoly
    delay: bool = False
    tau: tuple | None = (0.0, 0.0)

    def __mul__(self, other: IntervalRational) -> IntervalRational:
        tau = None
        if self.tau is not None and other.tau is not None:
            tau = (_down_signed(np.asarray(self.tau[0]) + other.tau[0]), _upr(np.asarray(self.tau[1]) + other.tau[1]))
        return IntervalRational(self.num * other.num, self.den * other.den, self.delay or other.delay, tau)

    def inverse(self) -> IntervalRational:
        if self.delay:
            raise UnsupportedExpressionError("a reciprocal of a dead time is not causal")
        return IntervalRational(self.den, self.num)

    def __add__(self, other: IntervalRational) -> IntervalRational:
        if self.delay or other.delay:
            raise UnsupportedExpressionError("a sum with a dead time term has no rational magnitude bound")
        return IntervalRational(self.num * other.den + other.num * self.den, self.den * other.den)

    def __neg__(self) -> IntervalRational:
        return IntervalRational(-self.num, self.den, self.delay, self.tau)


def _down_signed(x):
    """Round a signed value down (outward for a lower end); exact zeros stay zero."""
    x = np.asarray(x, dtype=float)
    return np.where(x == 0, 0.0, _down(x))


def _delay_of(arg: IntervalRational):
    """``tau`` as an interval when the exponent ``arg`` is ``-tau s`` (no constant term, a constant denominator)."""
    num, den = arg.num.trim(), arg.den.trim()
    if arg.delay or den.lo.shape[0] != 1 or num.lo.shape[0] != 2:
        return None
    if np.any(num.lo[0] != 0) or np.any(num.hi[0] != 0) or not (np.all(den.lo[0] > 0) or np.all(den.hi[0] < 0)):
        return None
    # tau = -num_1 / den_0: the four end-point quotients, rounded outward
    with np.errstate(all="ignore"):
        q = np.array([-num.lo[1] / den.lo[0], -num.lo[1] / den.hi[0], -num.hi[1] / den.lo[0],
                      -num.hi[1] / den.hi[0]])
    return _down_signed(q.min(axis=0)), _upr(q.max(axis=0))


_ONE = IntervalPoly.const(1.0)


def _rat(node, box):
    if isinstance(node, _Num):
        return IntervalRational(IntervalPoly.const(node.value), _ONE)
    if isinstance(node, _Name):
        if node.name == "s":
            return IntervalRational(IntervalPoly(np.array([0.0, 1.0]), np.array([0.0, 1.0])), _ONE)
        lo, hi = box[node.name]
        return IntervalRational(IntervalPoly.const(lo, hi), _ONE)
    if isinstance(node, _Neg):
        return -_rat(node.arg, box)
    if isinstance(node, _Exp):
        # |exp(-tau j w)| = 1 (folded constants never get here); tau enclosed when the argument is -tau s
        return IntervalRational(_ONE, _ONE, True, _delay_of(_rat(node.arg, box)))
    if isinstance(node, _Bin):
        n = _integer_exponent(node.right)
        base = _rat(node.left, box)
        out = IntervalRational(_ONE, _ONE)
        for _ in range(abs(n)):
            out = out * base
        return out if n >= 0 else out.inverse()
    assert isinstance(node, _Chain)
    out = _rat(node.first, box)
    for op, sub in node.rest:
        right = _rat(sub, box)
        if op == "+":
            out = out + right
        elif op == "-":
            out = out + (-right)
        elif op == "*":
            out = out * right
        else:
            out = out * right.inverse()
    return out


def rational_enclosure(expr: Expression, box) -> IntervalRational:
    """Numerator and denominator of ``expr`` with interval coefficients over ``box`` ({name: (lo, hi)}, floats).

    Built node by node exactly as :meth:`qft.expr.Expression.rational` builds
    the rational form (sums over the product of denominators, no
    cancellation), so for any parameter point of the box each coefficient of
    that point's rational form lies in the corresponding interval.  A dead
    time is a unit-modulus factor (``delay=True``); sums with one are refused.

    Example
    -------
    >>> r = rational_enclosure(Expression.parse("k/(s + a)"), {"k": (1.0, 2.0), "a": (3.0, 4.0)})
    >>> bool(r.num.lo[0] <= 1.0 and r.num.hi[0] >= 2.0), r.den.degree
    (True, 1)
    """
    with np.errstate(all="ignore"):
        return _rat(expr.tree, box)


@dataclass(frozen=True)
class PowerLaw:
    """``lo w^q <= |G(j w)| <= hi w^q`` on a frequency tail (``lo`` may be 0, ``hi`` may be inf)."""

    q: int
    lo: float
    hi: float

    def inverse(self) -> PowerLaw:
        return PowerLaw(-self.q, 0.0 if self.hi == _INF else float(_down(1.0 / self.hi)),
                        _INF if self.lo <= 0 else float(_up(1.0 / self.lo)))

    def __mul__(self, other: PowerLaw) -> PowerLaw:
        hi = _INF if _INF in (self.hi, other.hi) else float(_up(self.hi * other.hi))
        lo = float(_down(self.lo * other.lo)) if self.lo > 0 and other.lo > 0 else 0.0
        return PowerLaw(self.q + other.q, max(lo, 0.0), hi)


def _poly_law(p: IntervalPoly, w_end: float, high: bool):
    p = p.trim()
    amax, amin = p.abs_max(), p.abs_min()
    if high:
        n = p.lo.size - 1
        k = np.arange(n)
        rest = float(np.sum(amax[:n] * float(w_end) ** (k - n).astype(float))) if n else 0.0
        upper = float(_up(amax[n] + _up(rest)))
        lower = float(_down(amin[n] - _up(rest)))
        return n, max(lower, 0.0), upper
    m = p.lowest()
    k = np.arange(m + 1, p.lo.size)
    rest = float(np.sum(amax[m + 1:] * float(w_end) ** (k - m).astype(float))) if k.size else 0.0
    upper = float(_up(amax[m] + _up(rest)))
    lower = float(_down(amin[m] - _up(rest)))
    return m, max(lower, 0.0), upper


def power_law(r: IntervalRational, w_end: float, high: bool) -> PowerLaw:
    """Bounds ``lo w^q <= |r(j w)| <= hi w^q`` for every ``w >= w_end`` (``high``) or ``0 < w <= w_end``.

    High tail, ``N = sum a_k s^k`` of degree ``n``: ``|N(j w)| <= w^n sum |a_k| w_end^(k-n)``
    and ``|N(j w)| >= w^n (min|a_n| - sum_{k<n} max|a_k| w_end^(k-n))`` for ``w >= w_end``;
    the low tail is the same from the lowest coefficient up.  Valid for every
    coefficient point in the intervals (triangle inequality); a lower bound
    that is not positive is 0, an upper bound over a zero denominator bound is inf.
    """
    qn, nlo, nhi = _poly_law(r.num, w_end, high)
    qd, dlo, dhi = _poly_law(r.den, w_end, high)
    hi = _INF if dlo <= 0 or not math.isfinite(nhi) else float(_up(nhi / dlo))
    lo = 0.0 if nlo <= 0 or not math.isfinite(dhi) else float(_down(nlo / dhi))
    return PowerLaw(qn - qd, max(lo, 0.0), hi)
