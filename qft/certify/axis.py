"""Exact whole-axis verdicts for rational (delay-free) loops.

The dense checker (:func:`qft.check.check_design`) samples a decade beyond the
design frequencies; a lightly damped closed-loop pair above that span passes
unseen.  This module decides each weight spec on the *whole* axis instead.

For a real polynomial ``p``, ``|p(j w)|^2 = E(x)^2 + x O(x)^2`` with
``x = w^2`` (``E``, ``O`` the even and odd parts), a real polynomial in ``x``.
With ``L = N / D`` (controller and plant multiplied out) every weight spec is
``|A / B| <= |Wn / Wd|`` (``A/B`` the closed-loop quantity of
:mod:`qft.spectypes`: ``N/(D+N)``, ``D/(D+N)``, ``Np Dc/(D+N)``,
``Nc Dp/(D+N)``), so it holds for every ``w > 0`` iff

    q(x) = |Wn|^2 |B|^2 - |Wd|^2 |A|^2 >= 0   for every x > 0.

The sign of ``q`` is decided exactly:

1. ``w`` is scaled by ``w0``, the power of two nearest the geometric mean of
   the design frequencies (a power of two, so the scaling is exact in binary);
2. every float coefficient is converted *exactly* to an integer (floats are
   binary rationals; a transfer function's numerator and denominator share one
   power of two, so every ratio is unchanged);
3. roots of ``q`` at the span's ends (``x = 0``: DC; a band's edges) are
   divided out exactly; the remaining real roots on the span are counted and
   isolated by a Sturm sequence (integer, sign-preserving pseudo-remainders)
   and bisection at dyadic points;
4. the sign of ``q`` is evaluated exactly (integer arithmetic) at every
   isolating endpoint, at both span ends and, for ``x -> inf``, beyond
   Cauchy's root bound (the leading coefficient's sign).  ``q >= 0`` on the
   span iff every one of those signs is positive; a root whose isolating
   interval has the same sign at both ends is a touching (even-multiplicity)
   root: equality.

Large families (at least :data:`SCREEN_MIN_PLANTS` plants with a batched
rational form): every test polynomial is first formed for all plants at once in
binary64 with a rigorous running bound on its rounding error
(:class:`_FPoly`), and :func:`_positive_on` proves it positive on the span by
lower bounds on pieces of ``x`` (monotone split, then a centered Taylor form)
that account for every rounding.  A test so proven satisfies the exact sign
test (a PASS never rests on an unproven float); every other test, and the
:data:`SCREEN_WORST` tests of the lowest float margin (for the reported worst
point), go through steps 1-4.  A value proven negative at an interior point
refutes a test: the spec fails, and the exact test of the failing plants
supplies the report.

Only the *reported* worst point (margin, frequency, plant) uses floats: a
search of the margin seeded at a log grid, at the moduli and imaginary parts of
every pole and zero involved and at the isolated roots of ``q``, refined by
bounded Brent steps.  The pass/fail decision never uses it.

Tracking with a prefilter is the two tests ``|F T| <= |TU|`` and
``|F T| >= |TL|`` on the spec's band (the checker's convention), without a
prefilter the spread ``|T_i| / |T_k| <= |TU| / |TL|`` for every ordered pair
of plants on the band.

Discrete loops (:func:`certify_discrete`): for ``z = e^{j w T}``,
``|p(z)|^2 = r_0 + 2 sum_k r_k T_k(c)`` (``r_k`` the autocorrelation of the
coefficients, ``T_k`` Chebyshev polynomials, ``c = cos(w T)``), a polynomial
in ``c`` on ``[-1, 1]``; the same exact test applies.

Not certified here: loops with a dead time (``exp(-tau s)`` is not rational:
:class:`ValueError`), closed-loop pole stability (a separate question, see
:meth:`qft.loop.Loop.stability`), and parameters between the grid's plants.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from fractions import Fraction

import numpy as np

from ..check import EQUALITY_TOL_DB

__all__ = ["AxisVerdict", "certify_whole_axis", "certify_discrete", "MAX_SPREAD_PAIRS",
           "sign_on_interval", "SignResult"]

#: Tracking without a prefilter is certified pairwise (n (n - 1) ordered plant
#: pairs); above this many pairs the test is skipped and the verdict says
#: ``certified=False`` (and ``passed=False``: never a PASS that was not proven).
MAX_SPREAD_PAIRS = 5000

_LOG10_2 = math.log10(2.0)
_TRACKING = "tracking"
_WEIGHT_TYPES = ("stability", "output_disturbance", "input_disturbance", "control_effort")


# --------------------------------------------------------------------------
# the verdict
@dataclass(frozen=True)
class AxisVerdict:
    """One spec over every plant of the grid, decided on a whole span.

    Attributes
    ----------
    label, type : str
        The spec's label and type.
    passed : bool
        The spec holds on the whole span for every plant (exact sign test).
        Always False when ``certified`` is False.
    equality : bool
        Passed, and met with equality somewhere on the closed span (a touching,
        even-multiplicity root of the test polynomial, or a root at an end:
        e.g. a tracking corridor that closes at DC).
    worst_value, worst_limit : float
        The closed-loop quantity and its limit at the worst point (plain ratios).
    worst_margin_db : float
        ``20 log10(limit / value)`` (for a lower limit ``value / limit``) at the
        worst point, dB; negative where the spec fails.  A float estimate; its
        sign agrees with ``passed`` (clamped at 0 where rounding disagrees).
    worst_omega : float
        Frequency of the worst point, rad/s (0 for DC, ``inf`` for the limit
        ``w -> inf``).
    worst_plant : int
        Index of the worst plant (for a spread: the plant in the numerator).
    span : tuple of float
        The frequency span checked, rad/s: ``(0, inf)`` for the whole axis, a
        tracking spec's band ``[min, max]`` of its design frequencies.
    method : str
        How the verdict was obtained (or why it was not certified).
    certified : bool
        Whether the verdict is an exact certificate.
    violations : tuple of (float, float)
        Frequency intervals (rad/s, float approximations of the exact root
        brackets) where the worst plant violates the spec.
    """

    label: str
    type: str
    passed: bool
    equality: bool
    worst_value: float
    worst_limit: float
    worst_margin_db: float
    worst_omega: float
    worst_plant: int
    span: tuple[float, float]
    method: str
    certified: bool = True
    violations: tuple[tuple[float, float], ...] = ()

    def to_dict(self) -> dict:
        d = asdict(self)
        d["span"] = list(self.span)
        d["violations"] = [list(v) for v in self.violations]
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


# --------------------------------------------------------------------------
# exact integer polynomials, lowest power first
def _trim(p: list[int]) -> list[int]:
    p = list(p)
    while len(p) > 1 and p[-1] == 0:
        p.pop()
    return p or [0]


def _is_zero(p: list[int]) -> bool:
    return len(p) == 1 and p[0] == 0


def _add(a: list[int], b: list[int]) -> list[int]:
    n = max(len(a), len(b))
    return _trim([(a[i] if i < len(a) else 0) + (b[i] if i < len(b) else 0) for i in range(n)])


def _sub(a: list[int], b: list[int]) -> list[int]:
    return _add(a, [-c for c in b])


def _mul(a: list[int], b: list[int]) -> list[int]:
    if _is_zero(a) or _is_zero(b):
        return [0]
    out = [0] * (len(a) + len(b) - 1)
    for i, ai in enumerate(a):
        if ai:
            for j, bj in enumerate(b):
                out[i + j] += ai * bj
    return _trim(out)


def _prod(ps) -> list[int]:
    out = [1]
    for p in ps:
        out = _mul(out, p)
    return out


def _abs2_jw(p: list[int]) -> list[int]:
    """``|p(j w)|^2`` as a polynomial in ``x = w^2`` (integer coefficients, lowest first)."""
    even = [(-1) ** (k // 2) * p[k] for k in range(0, len(p), 2)]
    odd = [(-1) ** (k // 2) * p[k] for k in range(1, len(p), 2)]
    return _add(_mul(even, even), [0] + _mul(odd, odd) if odd else [0])


_CHEB: list[list[int]] = [[1], [0, 1]]


def _chebyshev(k: int) -> list[int]:
    while len(_CHEB) <= k:
        _CHEB.append(_sub([0] + [2 * c for c in _CHEB[-1]], _CHEB[-2]))
    return _CHEB[k]


def _abs2_unit_circle(p: list[int]) -> list[int]:
    """``|p(e^{j theta})|^2`` as a polynomial in ``c = cos(theta)`` (integer coefficients, lowest first)."""
    n = len(p)
    out = [sum(c * c for c in p)]
    for k in range(1, n):
        r = sum(p[i] * p[i + k] for i in range(n - k))
        if r:
            out = _add(out, [2 * r * c for c in _chebyshev(k)])
    return _trim(out)


def _sign_at(p: list[int], t: Fraction) -> int:
    """Exact sign of ``p(t)`` for a rational ``t``."""
    num, den = t.numerator, t.denominator          # den > 0: the sign of sum p_i num^i den^(d-i)
    d = len(p) - 1
    acc, rp = p[d], 1
    for i in range(d - 1, -1, -1):
        rp *= den
        acc = acc * num + p[i] * rp
    return (acc > 0) - (acc < 0)


def _content(p: list[int]) -> int:
    g = 0
    for c in p:
        g = math.gcd(g, c)
    return g or 1


def _primitive(p: list[int]) -> list[int]:
    g = _content(p)
    return [c // g for c in p] if g > 1 else p


def _signed_prem(a: list[int], b: list[int]) -> list[int]:
    """Remainder of ``|lc(b)|^delta a`` by ``b`` (a positive multiple of the true remainder)."""
    r = list(a)
    lb = b[-1]
    db = len(b) - 1
    delta = len(a) - len(b) + 1
    scale = abs(lb)
    sgn = 1 if lb > 0 else -1
    # classical pseudo-division by lc(b) (sign-tracked): each step multiplies r by |lb| and
    # subtracts sgn * r_lead * x^k b, so that the leading term cancels exactly
    steps = 0
    while len(r) - 1 >= db and not _is_zero(r):
        k = len(r) - 1 - db
        lead = r[-1]
        r = [c * scale for c in r]
        for i, bc in enumerate(b):
            r[i + k] -= sgn * lead * bc
        r = _trim(r[:-1]) if len(r) > 1 else [0]
        steps += 1
    # steps <= delta; bring every remainder to the same positive multiple |lb|^delta
    if steps < delta:
        r = [c * scale ** (delta - steps) for c in r]
    return _trim(r)


def _derivative(p: list[int]) -> list[int]:
    return _trim([i * p[i] for i in range(1, len(p))]) if len(p) > 1 else [0]


def _sturm(p: list[int]) -> list[list[int]]:
    seq = [_primitive(p), _primitive(_derivative(p))]
    while not _is_zero(seq[-1]) and len(seq[-1]) > 1:
        r = _signed_prem(seq[-2], seq[-1])
        if _is_zero(r):
            break
        seq.append(_primitive([-c for c in r]))
    return [s for s in seq if not _is_zero(s)]


def _variations(seq: list[list[int]], t: Fraction) -> int:
    v, last = 0, 0
    for s in seq:
        sg = _sign_at(s, t)
        if sg:
            if last and sg != last:
                v += 1
            last = sg
    return v


def _divide_root(p: list[int], t: Fraction) -> list[int]:
    """``p / (den x - num)`` for a rational root ``t = num/den`` of ``p`` (exact, integer)."""
    num, den = t.numerator, t.denominator
    n = len(p) - 1
    s = [0] * n
    s[n - 1], rem = divmod(p[n], den)
    assert rem == 0
    for i in range(n - 1, 0, -1):
        s[i - 1], rem = divmod(p[i] + num * s[i], den)
        assert rem == 0
    assert p[0] + num * s[0] == 0
    return _trim(s)


def _root_bound(p: list[int]) -> Fraction:
    """A power of two above every real root's modulus (Cauchy's bound)."""
    lead = abs(p[-1])
    m = max((abs(c) for c in p[:-1]), default=0)
    bound = 1 + -(-m // lead)
    return Fraction(1 << int(bound).bit_length())


@dataclass(frozen=True)
class SignResult:
    """The exact sign test of a polynomial on an interval (see :func:`sign_on_interval`).

    ``nonnegative``: ``p >= 0`` on the whole interval.  ``zero``: ``p`` is
    identically zero.  ``touching``: approximate locations of roots where
    ``p`` does not change sign (and roots at the ends).  ``negative``:
    approximate sub-intervals where ``p < 0``.  ``brackets``: approximate
    isolating intervals of every root (for seeding the float search).
    """

    nonnegative: bool
    zero: bool
    touching: tuple[float, ...]
    negative: tuple[tuple[float, float], ...]
    brackets: tuple[tuple[float, float], ...]
    n_roots: int


def _float_or_inf(x: Fraction) -> float:
    """``float(x)``, or +-inf where ``x`` lies beyond the float range (a reported point, not a decision)."""
    try:
        return float(x)
    except OverflowError:
        return math.inf if x > 0 else -math.inf


def sign_on_interval(p: list[int], lo: Fraction, hi: Fraction | None, max_depth: int = 4000,
                     rel_width: Fraction = Fraction(1, 1 << 44)) -> SignResult:
    """Decide exactly whether the integer polynomial ``p`` (lowest power first) is ``>= 0`` on ``[lo, hi]``.

    ``hi=None`` means ``[lo, inf)``.  Roots at ``lo`` and ``hi`` are divided out
    (and reported as touching: the interval's ends belong to it); the other
    real roots are isolated with a Sturm sequence and bisection; the sign is
    evaluated exactly between them.

    Example
    -------
    >>> r = sign_on_interval([1, -2, 1], Fraction(0), None)     # (x - 1)^2
    >>> r.nonnegative, r.touching
    (True, (1.0,))
    """
    p = _trim(p)
    if _is_zero(p):
        return SignResult(True, True, (), (), (), 0)
    touching: list[float] = []
    edge_lo = 0
    while len(p) > 1 and _sign_at(p, lo) == 0:
        p = _divide_root(p, lo)
        edge_lo += 1
    if edge_lo:
        touching.append(_float_or_inf(lo))
    if hi is not None:
        edge_hi = 0
        while len(p) > 1 and _sign_at(p, hi) == 0:
            p = [-c for c in _divide_root(p, hi)]        # divide by (hi - x) > 0 inside
            edge_hi += 1
        if edge_hi:
            touching.append(_float_or_inf(hi))
        top = hi
    else:
        top = max(_root_bound(p), lo + 1)
    if len(p) == 1:
        ok = p[0] > 0
        neg = () if ok else ((_float_or_inf(lo), _float_or_inf(top) if hi is not None else math.inf),)
        return SignResult(ok, False, tuple(touching), neg, (), 0)
    seq = _sturm(p)
    stack = [(lo, top, _variations(seq, lo), _variations(seq, top), 0)]
    isolated: list[tuple[Fraction, Fraction]] = []
    unresolved = False
    while stack:
        a, b, va, vb, depth = stack.pop()
        count = va - vb
        if count <= 0:
            continue
        if count == 1:
            isolated.append((a, b))
            continue
        if depth >= max_depth:        # unresolved cluster of roots: never a PASS that was not proven
            unresolved = True
            isolated.append((a, b))
            continue
        mid = (a + b) / 2
        k = 0
        while _sign_at(p, mid) == 0:                   # an exact rational root: split beside it
            k += 1
            mid = a + (b - a) * Fraction(2 * k + 1, 4 * k + 4)
        vm = _variations(seq, mid)
        stack.append((a, mid, va, vm, depth + 1))
        stack.append((mid, b, vm, vb, depth + 1))
    isolated = [_refine(p, seq, a, b, rel_width) for a, b in sorted(isolated)]
    points = sorted({lo, top, *[a for a, _ in isolated], *[b for _, b in isolated]})
    signs = {t: _sign_at(p, t) for t in points}
    inside = {a: b for a, b in isolated}
    negative: list[tuple[float, float]] = []
    for t0, t1 in zip(points[:-1], points[1:]):
        s0, s1 = signs[t0], signs[t1]
        if t0 in inside and inside[t0] == t1:
            if s0 == s1 > 0:
                touching.append(_float_or_inf((t0 + t1) / 2))
        if s0 < 0 or s1 < 0:
            negative.append((_float_or_inf(t0), _float_or_inf(t1)))
    if hi is None and signs[top] < 0:
        negative.append((_float_or_inf(top), math.inf))
    ok = all(s > 0 for s in signs.values()) and not unresolved
    brackets = tuple((_float_or_inf(a), _float_or_inf(b)) for a, b in isolated)
    return SignResult(ok, False, tuple(touching), tuple(_merge(negative)), brackets, len(isolated))


def _refine(p, seq, a, b, rel_width):
    """Shrink the isolating interval ``(a, b]`` of one root to a relative width ``rel_width``.

    A sign change is followed by the sign of ``p`` alone; a touching root by Sturm counts.
    """
    sa, sb = _sign_at(p, a), _sign_at(p, b)
    va = _variations(seq, a) if sa == sb else 0
    for _ in range(200):
        if b - a <= rel_width * max(abs(a), abs(b)):
            break
        mid = (a + b) / 2
        sm = _sign_at(p, mid)
        if sm == 0:                                    # the root itself, exactly: a tiny bracket around it
            h = min(rel_width * max(abs(mid), Fraction(1)), (mid - a) / 2, (b - mid) / 2)
            return mid - h, mid + h
        if sa != sb:
            a, b = (mid, b) if sm == sa else (a, mid)
        else:
            vm = _variations(seq, mid)
            a, b = (a, mid) if va - vm == 1 else (mid, b)
            if a == mid:
                va = vm
    return a, b


def _merge(iv):
    out: list[list[float]] = []
    for a, b in sorted(iv):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [tuple(x) for x in out]


# --------------------------------------------------------------------------
# transfer functions as exact integer polynomials (and float twins)
def _exact_pair(num, den, m: int, variable: str) -> tuple[list[int], list[int]]:
    """Numerator and denominator (highest power first, floats) as integer polynomials, lowest first.

    Both are multiplied by one power of two (the ratio is unchanged).  For
    ``variable == 's'`` the variable is scaled, ``s = 2^m sigma``, exactly.
    """
    ratios = [[c.as_integer_ratio() for c in np.asarray(p, dtype=float)[::-1]] for p in (num, den)]
    shift = max(int(d).bit_length() - 1 for r in ratios for _, d in r)
    polys = [[n << (shift - (int(d).bit_length() - 1)) for n, d in r] for r in ratios]
    if variable == "s" and m:
        deg = max(len(p) for p in polys) - 1
        polys = [[c << (m * k if m > 0 else -m * (deg - k)) for k, c in enumerate(p)] for p in polys]
    return _trim(polys[0]), _trim(polys[1])


class _Float:
    """A float twin of an integer polynomial: ``p_int = coeffs * 2^exp2`` (coeffs highest first)."""

    __slots__ = ("coeffs", "exp2", "roots")

    def __init__(self, p: list[int]):
        bits = max(abs(c).bit_length() for c in p)
        e = max(bits - 60, 0)
        self.exp2 = e
        self.coeffs = np.array([c / (1 << e) for c in reversed(p)], dtype=float)
        self.coeffs.flags.writeable = False        # shared between tests (see _float_twin)
        nz = np.flatnonzero(self.coeffs)
        c = self.coeffs[nz[0]:] if nz.size else self.coeffs[:0]
        self.roots = np.roots(c) if c.size > 1 and np.all(np.isfinite(c)) else np.zeros(0)

    def log2_abs(self, z: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return np.log2(np.abs(np.polyval(self.coeffs, z))) + self.exp2


def _float_twin(p: list[int]) -> _Float:
    """The :class:`_Float` of ``p``, shared by every test holding the same factor (a plant's in each spec)."""
    key = tuple(p)
    f = _FLOAT_TWINS.get(key)
    if f is None:
        if len(_FLOAT_TWINS) >= 50_000:
            _FLOAT_TWINS.clear()
        f = _FLOAT_TWINS[key] = _Float(p)
    return f


_FLOAT_TWINS: dict[tuple[int, ...], _Float] = {}


@dataclass
class _Test:
    """One exact test ``|vn/vd| <= |ln/ld|`` (``upper``) or ``>=`` (lower) on a span, with float twins."""

    vn: list
    vd: list
    ln: list
    ld: list
    upper: bool
    plant: int


def _q(t: _Test, abs2) -> list[int]:
    a = _mul(abs2(_prod(t.ln)), abs2(_prod(t.vd)))
    b = _mul(abs2(_prod(t.ld)), abs2(_prod(t.vn)))
    return _sub(a, b) if t.upper else _sub(b, a)


class _Evaluator:
    """Float margins (dB) of one test at frequencies ``omega`` (rad/s).

    Every factor's float twin is one row of a zero-padded coefficient matrix, evaluated by one
    vectorized Horner recurrence; each row keeps its own power-of-two scale, so the product of the
    factors never overflows (the sum of their ``log2 |.|`` is formed instead).
    """

    def __init__(self, t: _Test, point, frequency_of):
        self.t = t
        self.point = point
        self.frequency_of = frequency_of
        self.f = {k: [_float_twin(p) for p in getattr(t, k)] for k in ("vn", "vd", "ln", "ld")}
        rows = [(f, key) for key in ("vn", "vd", "ln", "ld") for f in self.f[key]]
        width = max((f.coeffs.size for f, _ in rows), default=1)
        self._coeffs = np.zeros((len(rows), width))
        for i, (f, _) in enumerate(rows):
            self._coeffs[i, width - f.coeffs.size:] = f.coeffs
        self._v_weight = np.array([{"vn": 1.0, "vd": -1.0}.get(key, 0.0) for _, key in rows])
        self._l_weight = np.array([{"ln": 1.0, "ld": -1.0}.get(key, 0.0) for _, key in rows])
        exp2 = np.array([float(f.exp2) for f, _ in rows])
        self._v_exp2 = float(self._v_weight @ exp2) if rows else 0.0
        self._l_exp2 = float(self._l_weight @ exp2) if rows else 0.0

    def values(self, omega):
        z = self.point(np.asarray(omega, dtype=float))
        shape = z.shape
        zf = z.ravel()
        c = self._coeffs
        y = np.zeros((c.shape[0], zf.size), dtype=np.result_type(zf, float))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for j in range(c.shape[1]):
                y = y * zf + c[:, j:j + 1]
            lg = np.log2(np.abs(y))
            # 0 * log2(0) = nan for rows that do not enter v (or lim): weight them out exactly
            v = np.where(self._v_weight[:, None] != 0, lg * self._v_weight[:, None], 0.0).sum(axis=0) + self._v_exp2
            lim = np.where(self._l_weight[:, None] != 0, lg * self._l_weight[:, None], 0.0).sum(axis=0) + self._l_exp2
            margin = 20.0 * _LOG10_2 * ((lim - v) if self.t.upper else (v - lim))
        v, lim, margin = v.reshape(shape), lim.reshape(shape), margin.reshape(shape)
        return np.nan_to_num(margin, nan=-np.inf, posinf=np.inf, neginf=-np.inf), v, lim

    def margin(self, omega):
        return self.values(omega)[0]

    def seeds(self):
        """Frequencies (rad/s) near which the margin may have an extremum: pole and zero moduli, imaginary parts."""
        out = []
        for fs in self.f.values():
            for f in fs:
                out.append(self.frequency_of(f.roots))
        return np.concatenate(out) if out else np.zeros(0)


def _coarse(ev: _Evaluator, lo: float, hi: float, extra, per_decade: int = 20, linear: int = 0):
    """Margins (dB) on a candidate grid of ``[lo, hi]`` rad/s (``lo`` may be 0, ``hi`` inf).

    The grid: ``per_decade`` log points per decade (over 18 decades around the
    seeds for an unbounded span), ``linear`` uniform points, and ``extra`` seeds
    (pole and zero moduli, root brackets).  Returns ``(omega, margin)`` sorted,
    and the limits of the margin at an unbounded end ``[(omega_end, margin)]``.
    """
    seeds = np.asarray(extra, dtype=float)
    seeds = seeds[np.isfinite(seeds) & (seeds > 0)]
    ga = lo if lo > 0 else (min(seeds.min(), 1.0) * 1e-6 if seeds.size else 1e-9)
    gb = hi if math.isfinite(hi) else (max(seeds.max(), 1.0) * 1e6 if seeds.size else 1e9)
    if lo == 0 and math.isfinite(hi):
        ga = min(ga, hi * 1e-9)
    n = int(per_decade * max(math.log10(gb / ga), 0.0)) + 2 if gb > ga else 1
    parts = [np.geomspace(ga, gb, n), seeds, [ga, gb]]
    if linear:
        parts.append(np.linspace(ga, gb, linear))
    cand = np.concatenate([np.asarray(p, dtype=float) for p in parts])
    cand = np.unique(cand[(cand >= ga) & (cand <= gb)])
    ends = [(w, _end_margin(ev, w)) for w, open_end in ((0.0, lo == 0), (math.inf, not math.isfinite(hi)))
            if open_end]
    return cand, ev.margin(cand), ends


def _zoom(ev: _Evaluator, cand: np.ndarray, m: np.ndarray, peaks: int = 6, rounds: int = 14,
          points: int = 17) -> tuple[float, float]:
    """Float minimum of the margin: the lowest local minima of ``m`` zoomed in (vectorized), ``(margin, omega)``."""
    j = int(np.argmin(m))
    best = (float(m[j]), float(cand[j]))
    if cand.size < 3:
        return best
    interior = np.flatnonzero((m[1:-1] <= m[:-2]) & (m[1:-1] <= m[2:])) + 1
    idx = np.r_[interior, 0, cand.size - 1]
    idx = np.unique(idx[np.argsort(m[idx], kind="stable")][:peaks])
    left = np.log(cand[np.maximum(idx - 1, 0)])
    right = np.log(cand[np.minimum(idx + 1, cand.size - 1)])
    t = np.linspace(0.0, 1.0, points)
    for _ in range(rounds):
        u = left[:, None] + (right - left)[:, None] * t[None, :]
        mm = ev.margin(np.exp(u).ravel()).reshape(u.shape)
        k = np.argmin(mm, axis=1)
        r = np.arange(u.shape[0])
        i_best = int(np.argmin(mm[r, k]))
        if mm[i_best, k[i_best]] < best[0]:
            best = (float(mm[i_best, k[i_best]]), float(math.exp(u[i_best, k[i_best]])))
        left = u[r, np.maximum(k - 1, 0)]
        right = u[r, np.minimum(k + 1, points - 1)]
    return best


def _zoom_many(evs, cands, ms, peaks: int = 6, rounds: int = 14,
               points: int = 17) -> list[tuple[float, float] | None]:
    """:func:`_zoom` of several tests at once: every round evaluates all their brackets in one Horner pass.

    The tests must share their frequency map (``ev.point``); the result is the same as calling
    :func:`_zoom` on each (the same brackets, the same points, the same arithmetic per row).
    """
    t = np.linspace(0.0, 1.0, points)
    best: list = []
    lefts, rights, owners = [], [], []
    for i, (cand, m) in enumerate(zip(cands, ms)):
        j = int(np.argmin(m))
        best.append((float(m[j]), float(cand[j])))
        if cand.size < 3:
            continue
        interior = np.flatnonzero((m[1:-1] <= m[:-2]) & (m[1:-1] <= m[2:])) + 1
        idx = np.r_[interior, 0, cand.size - 1]
        idx = np.unique(idx[np.argsort(m[idx], kind="stable")][:peaks])
        lefts.append(np.log(cand[np.maximum(idx - 1, 0)]))
        rights.append(np.log(cand[np.minimum(idx + 1, cand.size - 1)]))
        owners.append(np.full(idx.size, i))
    if not owners:
        return best
    left, right, owner = np.concatenate(lefts), np.concatenate(rights), np.concatenate(owners)
    users = np.unique(owner)
    # one coefficient matrix: the rows of every test, each row evaluated at its own test's brackets
    width = max(evs[i]._coeffs.shape[1] for i in users)
    row_test, coeffs, vw, lw, v0, l0, upper = [], [], [], [], [], [], []
    for i in users:
        c = evs[i]._coeffs
        coeffs.append(np.pad(c, ((0, 0), (width - c.shape[1], 0))))
        row_test.append(np.full(c.shape[0], i))
        vw.append(evs[i]._v_weight)
        lw.append(evs[i]._l_weight)
        v0.append(evs[i]._v_exp2)
        l0.append(evs[i]._l_exp2)
        upper.append(evs[i].t.upper)
    C = np.concatenate(coeffs)
    rows_of = np.concatenate(row_test)
    vw_all, lw_all = np.concatenate(vw)[:, None], np.concatenate(lw)[:, None]
    v0a, l0a, up = np.array(v0), np.array(l0), np.array(upper)
    point = evs[int(users[0])].point
    n_br = np.bincount(owner, minlength=len(cands))
    most = int(n_br.max())
    # brackets laid out per test: (test, slot); tests with fewer brackets repeat their last one
    slot = np.zeros((users.size, most), dtype=int)
    for k, i in enumerate(users):
        mine = np.flatnonzero(owner == i)
        slot[k] = np.r_[mine, np.full(most - mine.size, mine[-1])]
    starts = np.r_[0, np.cumsum([evs[i]._coeffs.shape[0] for i in users])[:-1]]
    for _ in range(rounds):
        u = left[:, None] + (right - left)[:, None] * t[None, :]          # (brackets, points)
        per_test = u[slot].reshape(users.size, most * points)              # (tests, most*points)
        z = point(np.exp(per_test))[np.searchsorted(users, rows_of)]       # (rows, most*points)
        y = np.zeros(z.shape, dtype=np.result_type(z, float))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for j in range(width):
                y = y * z + C[:, j:j + 1]
            lg = np.log2(np.abs(y))
            v = np.add.reduceat(np.where(vw_all != 0, lg * vw_all, 0.0), starts, axis=0) + v0a[:, None]
            lim = np.add.reduceat(np.where(lw_all != 0, lg * lw_all, 0.0), starts, axis=0) + l0a[:, None]
            mm = 20.0 * _LOG10_2 * np.where(up[:, None], lim - v, v - lim)
        mm = np.nan_to_num(mm, nan=-np.inf, posinf=np.inf, neginf=-np.inf).reshape(users.size, most, points)
        mm_br = np.empty((left.size, points))
        for k in range(users.size):
            mm_br[slot[k]] = mm[k]
        k_min = np.argmin(mm_br, axis=1)
        r = np.arange(left.size)
        vals = mm_br[r, k_min]
        for b in range(left.size):
            i = int(owner[b])
            if vals[b] < best[i][0]:
                best[i] = (float(vals[b]), float(math.exp(u[b, k_min[b]])))
        left = u[r, np.maximum(k_min - 1, 0)]
        right = u[r, np.minimum(k_min + 1, points - 1)]
    return best


def _end_margin(ev: _Evaluator, w_end: float) -> float:
    """The margin's limit for ``w -> 0`` or ``w -> inf`` from the extreme coefficients (dB)."""
    expo, logc = 0, 0.0
    for key, sg in (("vn", 1), ("vd", -1), ("ln", -1), ("ld", 1)):
        for f in ev.f[key]:
            nz = np.flatnonzero(f.coeffs)
            if nz.size == 0:
                return -math.inf if sg < 0 else math.inf
            c = f.coeffs[nz[0]:] if w_end else f.coeffs[:nz[-1] + 1]
            k = (c.size - 1) if w_end else (f.coeffs.size - 1 - nz[-1])
            lead = c[0] if w_end else c[-1]
            expo += sg * k
            logc += sg * (math.log2(abs(lead)) + f.exp2)
    if not ev.t.upper:
        expo, logc = -expo, -logc
    if expo:
        sign = expo if w_end else -expo
        return -math.inf if sign > 0 else math.inf
    return 20.0 * _LOG10_2 * -logc


def _decide(t: _Test, ev: _Evaluator, abs2, lo_x: Fraction, hi_x: Fraction | None, to_omega, span,
            linear: int = 0):
    """Exact sign test of one test, plus its coarse float margins (refined later if near the worst)."""
    sr = sign_on_interval(_q(t, abs2), lo_x, hi_x)
    extra = [to_omega(x) for br in sr.brackets for x in br if math.isfinite(x)]
    extra += [to_omega(x) for x in sr.touching]
    cand, m, ends = _coarse(ev, span[0], span[1], np.concatenate([np.asarray(extra, dtype=float), ev.seeds()]),
                            linear=linear)
    viol = tuple(sorted(tuple(sorted((to_omega(a), to_omega(b)))) for a, b in sr.negative))
    touching = [to_omega(x) for x in sr.touching]
    return dict(passed=sr.nonnegative, touching=touching, zero=sr.zero, cand=cand, m=m, ends=ends,
                coarse=min([float(m.min())] + [e[1] for e in ends]), plant=t.plant, ev=ev, violations=viol,
                n_roots=sr.n_roots, span=span)


def _finish(r: dict, zoomed: tuple[float, float] | None = None) -> tuple[float, float]:
    """The refined float worst ``(margin_db, omega)`` of one decided test, consistent with its exact sign.

    ``zoomed``: the test's :func:`_zoom` result when already computed (by :func:`_zoom_many`).
    """
    margin, omega = zoomed if zoomed is not None else _zoom(r["ev"], r["cand"], r["m"])
    for w_end, m_end in r["ends"]:
        if m_end <= margin + 1e-9:
            margin, omega = m_end, w_end
    if r["passed"]:
        margin = max(margin, 0.0)
        if r["touching"] or r["zero"]:
            margin, omega = 0.0, (r["touching"][0] if r["touching"] else r["span"][0])
    else:
        margin = min(margin, 0.0)
    return margin, omega


def _value_limit(ev: _Evaluator, omega: float) -> tuple[float, float]:
    if not math.isfinite(omega) or omega == 0.0:
        w = np.array([1e-12 if omega == 0.0 else 1e12])
        w = w * (1.0 if omega == 0.0 else 1.0)
    else:
        w = np.array([omega])
    _, v, lim = ev.values(w)
    return float(2.0 ** v[0]), float(2.0 ** lim[0])


# --------------------------------------------------------------------------
# the error-bounded float screen (many plants)
#: the screen runs for families of at least this many plants (below, every test goes through Sturm:
#: the cold ``qft check`` of a 37-plant spec is unchanged)
SCREEN_MIN_PLANTS = 64
#: per spec, this many tests with the lowest screened float margin are decided exactly as well, so the
#: reported worst point comes from the same exact test and float search as without the screen
SCREEN_WORST = 24
_U = 2.0 ** -53                    # unit roundoff of binary64
_TINY = 2.0 ** -1000               # products of two values whose moduli multiply to above this stay normal


class _FPoly:
    """Float polynomials in rows (lowest power first) with a rigorous bound on their rounding error.

    ``v`` holds the computed coefficients, ``M`` the same computation on the moduli of the inputs
    (every input is exact: a float coefficient scaled by powers of two), ``depth`` the largest number
    of roundings any monomial of the inputs went through, ``unsafe`` the rows where a product might
    have left the normal range.  Then (Higham, *Accuracy and Stability*, lemmas 3.1 and 3.3: each
    exact monomial ``t`` of the inputs is computed as ``t (1 + theta)``, ``|theta| <= gamma_depth``;
    additions never round on underflow) every exact coefficient lies within
    ``gamma_depth / (1 - gamma_depth) * M`` of ``v`` on a row that is not unsafe.
    """

    __slots__ = ("v", "M", "depth", "unsafe")

    def __init__(self, v, M, depth, unsafe):
        self.v, self.M, self.depth, self.unsafe = v, M, depth, unsafe

    @classmethod
    def exact(cls, v):
        v = np.atleast_2d(np.asarray(v, dtype=float))
        return cls(v, np.abs(v), 0, ~np.all(np.isfinite(v), axis=1))

    def __mul__(self, o):
        a, b = (self, o) if self.v.shape[1] <= o.v.shape[1] else (o, self)
        n = max(a.v.shape[0], b.v.shape[0])
        la, lb = a.v.shape[1], b.v.shape[1]
        v = np.zeros((n, la + lb - 1))
        M = np.zeros((n, la + lb - 1))
        for i in range(la):                  # each coefficient: at most la products, la - 1 additions
            v[:, i:i + lb] += a.v[:, i:i + 1] * b.v
            M[:, i:i + lb] += a.M[:, i:i + 1] * b.M
        with np.errstate(invalid="ignore", over="ignore"):
            small = (np.where(a.v != 0, np.abs(a.v), np.inf).min(axis=1)
                     * np.where(b.v != 0, np.abs(b.v), np.inf).min(axis=1)) < _TINY
            # the moduli too: a coefficient that cancelled to 0 in float but not exactly keeps a tiny
            # M, and a product of two such M's may underflow to 0, which would then read as a
            # structural zero (review finding: a false positivity proof at x -> inf)
            small |= (np.where(a.M != 0, a.M, np.inf).min(axis=1)
                      * np.where(b.M != 0, b.M, np.inf).min(axis=1)) < _TINY
        return _FPoly(v, M, a.depth + b.depth + la, a.unsafe | b.unsafe | small)

    def _combine(self, o, sign):
        w = max(self.v.shape[1], o.v.shape[1])
        n = max(self.v.shape[0], o.v.shape[0])
        v, M = np.zeros((n, w)), np.zeros((n, w))
        v[:, :self.v.shape[1]] += self.v
        M[:, :self.M.shape[1]] += self.M
        v[:, :o.v.shape[1]] += sign * o.v
        M[:, :o.M.shape[1]] += o.M
        return _FPoly(v, M, max(self.depth, o.depth) + 1, self.unsafe | o.unsafe)

    def __add__(self, o):
        return self._combine(o, 1.0)

    def __sub__(self, o):
        return self._combine(o, -1.0)

    def abs2_jw(self):
        """``|p(j w)|^2`` in ``x = w^2`` (the float twin of :func:`_abs2_jw`)."""
        k = np.arange(self.v.shape[1])
        sg = np.where((k // 2) % 2 == 0, 1.0, -1.0)
        ev = _FPoly((self.v * sg)[:, 0::2], self.M[:, 0::2], self.depth, self.unsafe)
        od = _FPoly((self.v * sg)[:, 1::2], self.M[:, 1::2], self.depth, self.unsafe)
        e2 = ev * ev
        if od.v.shape[1] == 0:
            return e2
        o2 = od * od
        shifted = _FPoly(np.c_[np.zeros(o2.v.shape[0]), o2.v], np.c_[np.zeros(o2.M.shape[0]), o2.M],
                         o2.depth, o2.unsafe)
        return e2 + shifted

    def error(self):
        """Rigorous bounds on ``|exact - v|`` per coefficient (valid on rows that are not unsafe)."""
        g = self.depth * _U
        if g >= 0.01:
            return np.full(self.v.shape, np.inf)
        return self.M * (1.0 + 1e-9) * (g / (1.0 - g)) / (1.0 - g)


def _prod_f(ps):
    out = ps[0]
    for p in ps[1:]:
        out = out * p
    return out


def _float_rows(num, den, m: int):
    """Numerator and denominator rows (highest first, floats) as lowest-first :class:`_FPoly` in ``sigma``.

    ``s = 2^m sigma`` multiplies the coefficient of ``s^k`` by ``2^(m k)``, and each row pair is
    scaled by one power of two so its largest coefficient lies in [0.5, 1): both exact in binary
    floating point (absent overflow and underflow below 2^-1022 in either step, which flag the
    row), and a common positive factor of a pair changes no test polynomial's sign.
    """
    num = np.atleast_2d(np.asarray(num, dtype=float))[:, ::-1]
    den = np.atleast_2d(np.asarray(den, dtype=float))[:, ::-1]
    w = max(num.shape[1], den.shape[1])
    num = np.c_[num, np.zeros((num.shape[0], w - num.shape[1]))]
    den = np.c_[den, np.zeros((den.shape[0], w - den.shape[1]))]
    orig_n, orig_d = num != 0, den != 0
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        powk = np.ldexp(1.0, m * np.arange(w))
        num, den = num * powk, den * powk
        # the first scaling is exact only while it stays in the normal range: a coefficient it pushed
        # below 2^-1022 (subnormal, or flushed to 0) lost bits that the second scaling cannot restore
        first_lost = (np.any(orig_n & ~(np.abs(num) >= np.finfo(float).tiny), axis=1)
                      | np.any(orig_d & ~(np.abs(den) >= np.finfo(float).tiny), axis=1))
        big = np.maximum(np.abs(num).max(axis=1), np.abs(den).max(axis=1))
        _, e = np.frexp(np.where(np.isfinite(big) & (big > 0), big, 1.0))
        num, den = np.ldexp(num, -e[:, None]), np.ldexp(den, -e[:, None])
        # a coefficient that left the normal range lost bits: those rows are not exact (the screen skips them)
        lost = (first_lost | np.any(orig_n & ~(np.abs(num) >= 2.0 ** -1000), axis=1)
                | np.any(orig_d & ~(np.abs(den) >= 2.0 ** -1000), axis=1)
                | ~np.isfinite(big) | ~np.all(np.isfinite(num) & np.isfinite(den), axis=1))
    fn, fd = _FPoly.exact(np.nan_to_num(num)), _FPoly.exact(np.nan_to_num(den))
    fn.unsafe = fn.unsafe | lost
    fd.unsafe = fd.unsafe | lost
    return fn, fd


def _powers(t: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray]:
    """``t^k`` for ``k = 0 .. d`` (``t`` in ``[0, 1]``): ``(lower, upper)`` stand-ins, shape ``(t.size, d + 1)``.

    The float powers by repeated multiplication (relative error ``gamma_k`` while normal); a power
    computed below ``2^-1000`` (so the exact one is below ``2^-1000 / (1 - gamma_k) < 2^-999``) is
    replaced by 0 in ``lower`` and by ``2^-999`` in ``upper``, which bound the exact power from below
    and above (and keep subnormal numbers, slow in hardware, out of the sums).
    """
    lo, up = _powers_t(t, d)
    return lo.T, up.T


def _powers_t(t: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_powers` laid out ``(d + 1, t.size)`` (each power one contiguous row; the same values)."""
    P = np.empty((d + 1, t.size))
    P[0] = 1.0
    with np.errstate(under="ignore"):
        for k in range(1, d + 1):
            P[k] = np.maximum(P[k - 1], 2.0 ** -1000) * t if k > 1 else t
    tiny = P < 2.0 ** -1000
    return np.where(tiny, 0.0, P), np.where(tiny, 2.0 ** -999, P)


def _taylor_shift(p: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Coefficients (lowest first) of ``p(c + delta)`` in ``delta``, row-wise, by repeated synthetic division."""
    return _taylor_shift_t(np.ascontiguousarray(p.T), c).T


def _taylor_shift_t(a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """:func:`_taylor_shift` on coefficients laid out ``(..., d + 1, pieces)`` (the same operations per element).

    Every leading index (e.g. the float coefficients and their error bounds stacked) is shifted at once.
    """
    a = a.copy()
    d = a.shape[-2] - 1
    for i in range(d):
        for k in range(d - 1, i - 1, -1):
            a[..., k, :] += c * a[..., k + 1, :]
    return a


def _centered_lower(v: np.ndarray, E: np.ndarray, ta: np.ndarray, tb: np.ndarray) -> np.ndarray:
    """A rigorous lower bound of the exact polynomial on each piece ``[ta, tb]`` from its Taylor form.

    Proof sketch.  With ``c`` the (rounded) middle and ``h >= max(c - ta, tb - c)``,
    ``q*(c + delta) = sum_j T*_j delta^j`` for ``|delta| <= h``, so
    ``q* >= T*_0 - sum_{j>=1} |T*_j| h^j``.  The shift of the float coefficients ``v`` computes
    ``T_j`` with each monomial ``v_k c^(k-j)`` through at most ``2 d`` roundings, so
    ``|T~_j - T*_j| <= gamma_{2d} T_j(|v|) + T_j(E)`` (``T_j(.)`` the shift of those nonnegative
    coefficients, computed in float from below by at most a factor ``1 - gamma_{2d}``).  The final
    sum's rounding is bounded as in :func:`_positive_on`.  Unlike the monotone split it converges
    where large terms of opposite signs cancel (a lightly damped mode at a high frequency).
    """
    return _centered_lower_t(np.ascontiguousarray(v.T), np.ascontiguousarray(E.T), ta, tb)


def _centered_lower_t(vt: np.ndarray, Et: np.ndarray, ta: np.ndarray, tb: np.ndarray) -> np.ndarray:
    """:func:`_centered_lower` on coefficients laid out ``(d + 1, pieces)``: the same bound, contiguous rows.

    The two shifts (of ``v`` and of the error coefficients) run stacked, each element through the
    same operations as one at a time; the sums over the powers run in another order than a row-wise
    sum, which the rounding term ``rho`` covers for any order (as in :func:`_positive_on`).
    """
    d = vt.shape[0] - 1
    g = 2 * d * _U / (1 - 2 * d * _U)
    rho = 3 * (d + 2) * _U / (1 - 3 * (d + 2) * _U)
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        c = 0.5 * ta + 0.5 * tb
        h = np.nextafter(np.maximum(c - ta, tb - c), np.inf)
        TS = _taylor_shift_t(np.stack([vt, g * np.abs(vt) + Et]), c)
        T, S = TS[0], TS[1] * ((1.0 + 1e-9) / (1.0 - g))
        hp = _powers_t(np.minimum(h, 1.0), d)[1] if d else np.ones((1, vt.shape[1]))
        hp = np.where(h[None, :] <= 1.0, hp, np.inf)
        rest = ((np.abs(T[1:]) + S[1:]) * hp[1:]).sum(axis=0)
        tot = np.abs(T[0]) + S[0] + rest
        lb = T[0] - S[0] - rest - rho * tot - 2.0 ** -1070 * (d + 2) * (1.0 + tot)
    return np.where(np.isfinite(lb), lb, -np.inf)


def _reversed_rows(a: np.ndarray, v: np.ndarray, E: np.ndarray) -> np.ndarray:
    """Each row of ``a`` reversed about its own row's degree in ``(v, E)``: ``out[r, j] = a[r, d_r - j]``.

    ``d_r`` is the highest power whose coefficient is not exactly zero (``v != 0`` or ``E != 0``:
    with ``v = E = 0`` the exact coefficient is 0, ``|q*_k - v_k| <= E_k``).  Then ``q*(x) = x^d_r
    q*_rev(1/x)`` with the true leading coefficient at ``t = 1/x = 0``; the reversal about the
    padded width instead would put a structural zero there (an improper controller's padded
    denominator, say) and no piece touching ``t = 0`` could ever be proven positive.
    Columns beyond ``d_r`` are 0.
    """
    n, w = a.shape
    live = (v != 0) | (E != 0)
    d_r = np.where(live.any(axis=1), w - 1 - np.argmax(live[:, ::-1], axis=1), 0)
    j = np.arange(w)
    src = d_r[:, None] - j[None, :]
    out = np.take_along_axis(a, np.clip(src, 0, w - 1), axis=1)
    return np.where(src >= 0, out, 0.0)


def _positive_on(q: _FPoly, x_lo: float, x_hi: float, rounds: int = 14, max_pieces: int = 192,
                 stop_on_refuted: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``q`` (polynomials in ``x``) proven ``> 0`` on ``[x_lo, x_hi]``, and rows proven negative inside.

    ``x_hi`` may be inf.  Returns ``(proven, refuted)`` boolean arrays over the rows; a row may be
    neither (then only the exact test decides it).  ``stop_on_refuted``: stop refining once a row is
    refuted (the caller's spec fails whatever the others give; they stay unproven).

    Proof sketch.  Let ``q*`` be the exact polynomial; ``|q*_k - v_k| <= E_k`` (:meth:`_FPoly.error`).
    ``[x_lo, x_hi]`` is covered by pieces of ``[0, 1]`` in ``t = x`` (up to ``x = 1``) and in
    ``t = 1/x`` beyond (``q*(x) = x^d_r q*_rev(1/x)`` with ``x^d_r > 0``, ``d_r`` the row's own degree:
    :func:`_reversed_rows`), the ends rounded outward.  On a
    piece ``[ta, tb]``, ``t >= 0``, so each term ``q*_k t^k >= min(v_k ta^k, v_k tb^k) - E_k tb^k``; the
    float evaluation of that sum is off by at most ``gamma_{3(d+2)} sum (|v_k| + E_k) tb^k`` plus
    ``2^-1070 (d + 2) (1 + sum (|v_k| + E_k))`` for products that underflow (binary64, round to
    nearest, gradual underflow).  A piece whose lower bound minus those errors is positive has
    ``q* > 0`` on it; pieces that are not are split (geometrically) up to ``rounds`` times.  A row
    is proven only when every piece is; never when it is unsafe or not finite.  Symmetrically,
    ``q*(ta) <= sum v_k ta^k + sum E_k ta^k`` + the same rounding terms: where that is negative at
    a piece end strictly inside the span (not one of the outward-rounded ends), ``q* < 0`` there
    and the row is refuted (the exact test would find the same sign there).
    """
    n, width = q.v.shape
    d = width - 1
    E = q.error()
    ok_row = ~np.broadcast_to(q.unsafe, (n,)) & np.all(np.isfinite(q.v), axis=1) & np.all(np.isfinite(E), axis=1)
    rho = 3 * (d + 2) * _U / (1 - 3 * (d + 2) * _U)
    sides = []
    if x_lo < 1.0:
        sides.append((0, x_lo, min(x_hi, 1.0)))
    if x_hi > 1.0:
        t_lo = 0.0 if math.isinf(x_hi) else float(np.nextafter(1.0 / x_hi, 0.0))
        t_hi = min(1.0, float(np.nextafter(1.0 / max(x_lo, 1.0), np.inf)))
        sides.append((1, t_lo, t_hi))
    proven = ok_row.copy()
    refuted = np.zeros(n, dtype=bool)
    if not sides:
        return proven, refuted
    V = np.stack([q.v, _reversed_rows(q.v, q.v, E)])
    Eb = np.stack([E, _reversed_rows(E, q.v, E)])
    A = np.abs(V) + Eb
    with np.errstate(over="ignore", invalid="ignore"):
        tau_row = 2.0 ** -1070 * (d + 2) * (1.0 + A[0].sum(axis=1))
    # a piece end strictly inside the span (for refutations): away from the outward-rounded ends
    inner_lo = np.array([1.0, 1.0])
    inner_hi = np.array([0.0, 0.0])
    live = np.flatnonzero(ok_row)
    side_of, cuts_of = [], []
    for s, t0, t1 in sides:
        # x = 1, where the two sides meet, is inside the span when both sides are there
        inner_lo[s] = max(t0 * (1 + 1e-9), 2.0 ** -1000)
        inner_hi[s] = 1.5 if (t1 == 1.0 and len(sides) == 2) else t1 * (1 - 1e-9)
        if t0 == 0.0:
            cuts = np.r_[0.0, t1 * np.geomspace(2.0 ** -48, 1.0, 17)]
        else:
            cuts = np.geomspace(t0, t1, max(2, int(math.log2(t1 / t0) / 3) + 2)) if t1 > t0 else np.array([t0, t1])
            cuts[0], cuts[-1] = t0, t1
        side_of.append(s)
        cuts_of.append(cuts)
    # round 0: every row on the same cuts, so each bound is a sum over k of a column times a row of the
    # cuts' powers (any summation order is within the gamma bound: each product passes through at most
    # d + 2 roundings).  Plain numpy, no BLAS: a threaded matrix product is slow on a loaded machine.
    Vp, Vm = np.maximum(V, 0.0), np.maximum(-V, 0.0)
    slack = Eb + rho * A
    r_parts, sd_parts, a_parts, b_parts = [], [], [], []
    for s, cuts in zip(side_of, cuts_of):
        p_lo, p_up = _powers(cuts, d)
        pa_lo, pb_up = p_lo[:-1], p_up[1:]
        vp, vm, sk = Vp[s, live], Vm[s, live], slack[s, live]
        lb = np.zeros((live.size, cuts.size - 1))
        ub = np.zeros((live.size, cuts.size))          # upper bounds of q* at every cut
        with np.errstate(over="ignore", invalid="ignore", under="ignore"):
            for j in range(d + 1):
                lb += vp[:, j:j + 1] * pa_lo[None, :, j] - vm[:, j:j + 1] * pb_up[None, :, j] \
                    - (1.0 + 1e-9) * sk[:, j:j + 1] * pb_up[None, :, j]
                ub += vp[:, j:j + 1] * p_up[None, :, j] - vm[:, j:j + 1] * p_lo[None, :, j] \
                    + (1.0 + 1e-9) * sk[:, j:j + 1] * p_up[None, :, j]
            lb -= tau_row[live, None]
            ub += tau_row[live, None]
        inner = (cuts > inner_lo[s]) & (cuts < inner_hi[s])
        neg = (ub < 0) & inner[None, :]
        refuted[live[neg.any(axis=1)]] = True
        bad_r, bad_k = np.nonzero(~(lb > 0))
        r_parts.append(live[bad_r])
        sd_parts.append(np.full(bad_r.size, s))
        a_parts.append(cuts[:-1][bad_k])
        b_parts.append(cuts[1:][bad_k])
    r, sd, a, b = (np.concatenate(x) for x in (r_parts, sd_parts, a_parts, b_parts))
    # (side, row) flattened to side * n + row, coefficients first: the refinement gathers columns
    VT, EbT = (np.ascontiguousarray(X.reshape(2 * n, d + 1).T) for X in (V, Eb))
    VpT, VmT, slackT = (np.ascontiguousarray(X.reshape(2 * n, d + 1).T) for X in (Vp, Vm, slack))
    keep = ~refuted[r]
    r, sd, a, b = r[keep], sd[keep], a[keep], b[keep]
    for _ in range(rounds):
        if r.size == 0 or (stop_on_refuted and refuted.any()):
            break
        # too many pieces for one row: give it to the exact test
        counts = np.bincount(r, minlength=n)
        over = counts > max_pieces // 2
        if over.any():
            keep = ~over[r]
            proven[over] = False
            r, sd, a, b = r[keep], sd[keep], a[keep], b[keep]
        mid = np.where(a == 0.0, b * 2.0 ** -24, np.sqrt(a) * np.sqrt(b))
        r, sd = np.r_[r, r], np.r_[sd, sd]
        a, b = np.r_[a, mid], np.r_[mid, b]
        bad = np.zeros(r.size, dtype=bool)
        neg = np.zeros(r.size, dtype=bool)
        for c in range(0, r.size, 65536):
            sl = slice(c, c + 65536)
            # the pieces' coefficients laid out (d + 1, pieces): every power one contiguous row
            idx = sd[sl] * n + r[sl]
            vp, vm, sk = VpT[:, idx], VmT[:, idx], slackT[:, idx]
            pa_lo, pa_up = _powers_t(a[sl], d)
            _, pb_up = _powers_t(b[sl], d)
            with np.errstate(over="ignore", invalid="ignore", under="ignore"):
                lb = (vp * pa_lo).sum(axis=0) - (vm * pb_up).sum(axis=0) - (1.0 + 1e-9) * (sk * pb_up).sum(axis=0) \
                    - tau_row[r[sl]]
                # the centered form where the monotone bound did not prove the piece (max of two bounds)
                weak = np.flatnonzero(~(lb > 0))
                if weak.size:
                    lb[weak] = np.fmax(lb[weak], _centered_lower_t(VT[:, idx[weak]], EbT[:, idx[weak]],
                                                                   a[sl][weak], b[sl][weak]))
                ub = (vp * pa_up).sum(axis=0) - (vm * pa_lo).sum(axis=0) + (1.0 + 1e-9) * (sk * pa_up).sum(axis=0) \
                    + tau_row[r[sl]]
            bad[sl] = ~(lb > 0)
            neg[sl] = (ub < 0) & (a[sl] > inner_lo[sd[sl]]) & (a[sl] < inner_hi[sd[sl]])
        if neg.any():
            refuted[np.unique(r[neg])] = True
        bad &= ~refuted[r]
        r, sd, a, b = r[bad], sd[bad], a[bad], b[bad]
    proven[np.unique(r)] = False
    proven &= ~refuted
    return proven, refuted


def _log_ratio_rows(a: np.ndarray, b: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``log2(a(x) / b(x))`` row-wise (coefficients lowest first, common width; ``x`` (rows, points) > 0).

    Evaluated at ``x`` where ``x <= 1`` and through the reversed polynomials at ``1/x`` beyond, so no
    power overflows.  A float estimate for ranking (never a decision).
    """
    rev = x > 1.0
    t = np.where(rev, 1.0 / x, x)
    ya = np.zeros(x.shape)
    yb = np.zeros(x.shape)
    w = a.shape[1]
    for j in range(w):                               # Horner from the top in x, or from the bottom in 1/x
        ca = np.where(rev, a[:, j:j + 1], a[:, w - 1 - j:w - j])
        cb = np.where(rev, b[:, j:j + 1], b[:, w - 1 - j:w - j])
        ya = ya * t + ca
        yb = yb * t + cb
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.log2(np.abs(ya)) - np.log2(np.abs(yb))
    return np.nan_to_num(out, nan=-np.inf)


def _screen_tests(spec, f, wparts):
    """The float twins of one spec's tests for every plant: ``[(q, qa, qb, upper)]`` (one entry per test kind).

    ``f``: the loop's float rows (:func:`_float_rows`): ``Nc, Dc`` (one row), ``Np, Dp`` (a row per
    plant) and, for tracking, ``Fn, Fd``; ``wparts``: ``(Wn, Wd)`` of a weight, or ``(TLp, TUp)``.
    The same factors, products and ``|.|^2`` as :func:`_tests_for` and :func:`_q`.
    """
    N, D = f["Nc"] * f["Np"], f["Dc"] * f["Dp"]
    B = D + N
    if spec.type in _WEIGHT_TYPES:
        A = {"stability": [N], "output_disturbance": [D], "input_disturbance": [f["Np"], f["Dc"]],
             "control_effort": [f["Nc"], f["Dp"]]}[spec.type]
        Wn, Wd = wparts
        kinds = [(A, [B], [Wn], [Wd], True)]
    else:
        (TLn, TLd), (TUn, TUd) = wparts
        kinds = [([f["Fn"], N], [f["Fd"], B], [TUn], [TUd], True),
                 ([f["Fn"], N], [f["Fd"], B], [TLn], [TLd], False)]
    out = []
    for vn, vd, ln, ld, upper in kinds:
        a = _prod_f(ln).abs2_jw() * _prod_f(vd).abs2_jw()
        b = _prod_f(ld).abs2_jw() * _prod_f(vn).abs2_jw()
        out.append((a - b if upper else b - a, a, b, upper))
    return out


def _rank_margins(a: _FPoly, b: _FPoly, upper: bool, x_grid: np.ndarray, x_seeds: np.ndarray,
                  refine: int = 2048) -> np.ndarray:
    """Float margins (dB) of every row: the least over ``x_grid`` (common) and ``x_seeds`` (per row).

    For ranking the plants only (which tests the exact path re-decides for the reported worst
    point).  On the common grid by Horner in ``x`` (``x <= 1``) or in ``1/x`` with the reversed
    coefficients (``x > 1``), so no power overflows; then the ``refine`` lowest rows are zoomed in
    around their grid minimum (3 rounds of 17 points), so that plants whose margins differ by less
    than the grid's resolution are ranked by their refined minimum.
    """
    n = max(a.v.shape[0], b.v.shape[0])
    w = max(a.v.shape[1], b.v.shape[1])
    av = np.zeros((n, w))
    bv = np.zeros((n, w))
    av[:, :a.v.shape[1]] = a.v
    bv[:, :b.v.shape[1]] = b.v
    lo, hi = x_grid[x_grid <= 1.0], 1.0 / x_grid[x_grid > 1.0]
    k = np.arange(w)
    sign = 1.0 if upper else -1.0
    with np.errstate(divide="ignore", invalid="ignore", under="ignore", over="ignore"):
        parts, xs = [], []
        for t, rev in ((lo, False), (hi, True)):
            if t.size:
                ya = np.zeros((n, t.size))
                yb = np.zeros((n, t.size))
                for j in (k if rev else k[::-1]):            # Horner in x (from the top) or in 1/x
                    ya = ya * t + av[:, j:j + 1]
                    yb = yb * t + bv[:, j:j + 1]
                parts.append(sign * (np.log2(np.abs(ya)) - np.log2(np.abs(yb))))
                xs.append(np.broadcast_to(1.0 / t if rev else t, (n, t.size)))
        parts.append(sign * _log_ratio_rows(av, bv, x_seeds))
        xs.append(x_seeds)
        lr = np.nan_to_num(np.concatenate(parts, axis=1), nan=-np.inf)
        x_all = np.concatenate(xs, axis=1)
        j_min = np.argmin(lr, axis=1)
        m = lr[np.arange(n), j_min]
        x0 = x_all[np.arange(n), j_min]
        step = float(np.max(x_grid[1:] / x_grid[:-1])) if x_grid.size > 1 else 2.0
        rows = np.argsort(m, kind="stable")[:refine]
        lo_x, hi_x = x0[rows] / step, x0[rows] * step
        u = np.linspace(0.0, 1.0, 17)
        for _ in range(3):
            pts = np.exp(np.log(lo_x)[:, None] + (np.log(hi_x) - np.log(lo_x))[:, None] * u[None, :])
            pts = np.clip(pts, x_grid[0], x_grid[-1])
            mm = np.nan_to_num(sign * _log_ratio_rows(av[rows], bv[rows], pts), nan=-np.inf)
            kk = np.argmin(mm, axis=1)
            r_ = np.arange(rows.size)
            m[rows] = np.fmin(m[rows], mm[r_, kk])
            lo_x, hi_x = pts[r_, np.maximum(kk - 1, 0)], pts[r_, np.minimum(kk + 1, u.size - 1)]
    return np.nan_to_num(10.0 * _LOG10_2 * m, nan=-np.inf)


def _closed_loop_seeds(f, n: int) -> np.ndarray:
    """``x = |p|^2`` and ``Im(p)^2`` of every plant's closed-loop poles ``p`` (sigma units), rows padded with 1."""
    N, D = f["Nc"] * f["Np"], f["Dc"] * f["Dp"]
    B = (D + N).v
    B = np.broadcast_to(B, (n, B.shape[1]))
    nz = np.flatnonzero(np.any(B != 0, axis=0))
    B = B[:, :nz[-1] + 1] if nz.size else B[:, :1]
    deg = B.shape[1] - 1
    out = np.ones((n, 2 * max(deg, 1)))
    if deg < 1:
        return out
    good = (B[:, -1] != 0) & np.all(np.isfinite(B), axis=1)
    if good.any():
        Bg = B[good]
        mats = np.zeros((Bg.shape[0], deg, deg))
        mats[:, 0, :] = -Bg[:, -2::-1] / Bg[:, -1:]
        if deg > 1:
            mats[:, 1:, :-1] = np.eye(deg - 1)
        ok = np.all(np.isfinite(mats), axis=(1, 2))
        ev = np.ones((Bg.shape[0], deg), dtype=complex)
        if ok.any():
            ev[ok] = np.linalg.eigvals(mats[ok])
        x = np.c_[np.abs(ev) ** 2, ev.imag ** 2]
        out[good] = np.where(np.isfinite(x) & (x > 0), x, 1.0)
    return out


def _screened_results(kinds, exact_tests, decide, x_lo: float, x_hi: float, x_grid, x_seeds):
    """Decide one spec's tests for every plant: the screen, then the exact test where it must.

    ``kinds``: :func:`_screen_tests`; ``exact_tests(i)``: plant ``i``'s exact tests (same order);
    ``decide``: the exact decision of one test (:func:`_decide`).  Every test the screen does not
    prove is decided exactly (unless the screen refuted one: the spec fails whatever they give),
    and so are the :data:`SCREEN_WORST` tests of the lowest float margin, for the reported worst
    point; when the screen refuted tests, those are decided exactly in margin order until one fails
    (and if none fails, every test the screen did not prove is decided exactly after all).

    Why a PASS stays exact: the spec passes iff every test's polynomial is ``>= 0`` on the span;
    a test proven by :func:`_positive_on` has it ``> 0`` there, every other test went through
    :func:`sign_on_interval`.  Returns ``(results, n_screened, n_refuted)``.
    """
    proven, refuted, rank = [], [], []
    for q, a, b, upper in kinds:
        p, r = _positive_on(q, x_lo, x_hi, stop_on_refuted=True)
        proven.append(p)
        refuted.append(r)
        rank.append(_rank_margins(a, b, upper, x_grid, x_seeds))
    P, R, K = np.stack(proven, axis=1), np.stack(refuted, axis=1), np.stack(rank, axis=1)
    n, J = P.shape
    order = np.argsort(K.ravel(), kind="stable")
    chosen = set(int(t) for t in order[:SCREEN_WORST])
    if not R.any():
        chosen |= set(int(t) for t in np.flatnonzero(~P.ravel()))
    cache: dict[int, list] = {}

    def run(t):
        i, j = divmod(t, J)
        if i not in cache:
            cache[i] = exact_tests(i)
        return decide(cache[i][j])

    rank_of = np.empty(order.size, dtype=np.intp)
    rank_of[order] = np.arange(order.size)
    results = [run(t) for t in sorted(chosen, key=lambda t: rank_of[t])]
    done = set(chosen)
    if R.any() and all(r["passed"] for r in results):
        failed = False
        for t in order[R.ravel()[order]]:
            if int(t) in done:
                continue
            done.add(int(t))
            results.append(run(int(t)))
            if not results[-1]["passed"]:
                failed = True
                break
        if not failed:
            # every refutation was contradicted by the exact test: the FAIL the refutations promised is
            # not there, so the tests the screen did not prove are all decided exactly, as without them
            # (the screen first finishes the proofs it stopped at the refutation: fewer exact tests)
            P = np.stack([_positive_on(q, x_lo, x_hi)[0] for q, _, _, _ in kinds], axis=1)
            for t in order:
                if int(t) not in done and not P.ravel()[t]:
                    done.add(int(t))
                    results.append(run(int(t)))
    screened = int(np.count_nonzero(P.ravel())) - sum(1 for t in chosen if P.ravel()[t])
    return results, screened, int(np.count_nonzero(R))


# --------------------------------------------------------------------------
# the loop's tests per spec
def _rational(expr, what):
    r = expr.rational()
    if r.delay:
        raise ValueError(f"{what} has a dead time (exp(-{r.delay:g} s)): the whole-axis certificate "
                         f"covers rational (delay-free) loops only")
    return r


def _resolve_specs(problem, specs):
    if specs is None:
        return tuple(problem.specs)
    out = []
    for s in specs:
        out.append(problem.spec(s) if isinstance(s, str) else s)
    return tuple(out)


def _band(problem, spec):
    f = np.asarray(spec.frequencies if spec.frequencies is not None else problem.frequencies, dtype=float)
    return float(f.min()), float(f.max())


def _w0_exponent(problem) -> int:
    w = np.asarray(problem.frequencies, dtype=float)
    return int(round(float(np.mean(np.log2(w)))))


def _tests_for(spec, loopparts, fparts, tlparts, tuparts, pair_plants):
    """The exact tests of one spec for one plant (or one pair)."""
    Nc, Dc, Np, Dp, i = loopparts
    N, D = _mul(Nc, Np), _mul(Dc, Dp)
    B = _add(D, N)
    if spec.type in _WEIGHT_TYPES:
        A = {"stability": [N], "output_disturbance": [D], "input_disturbance": [Np, Dc],
             "control_effort": [Nc, Dp]}[spec.type]
        Wn, Wd = fparts
        return [_Test(A, [B], [Wn], [Wd], True, i)]
    TLn, TLd = tlparts
    TUn, TUd = tuparts
    if fparts is not None:
        Fn, Fd = fparts
        return [_Test([Fn, N], [Fd, B], [TUn], [TUd], True, i),
                _Test([Fn, N], [Fd, B], [TLn], [TLd], False, i)]
    raise AssertionError


def certify_whole_axis(problem, loop, specs=None, tracking_band: bool = True,
                       max_spread_pairs: int = MAX_SPREAD_PAIRS) -> tuple[AxisVerdict, ...]:
    """Certify every spec of ``problem`` on the whole frequency axis, exactly.

    Parameters
    ----------
    problem : qft.spec.Problem
        Plant set (rational, delay-free plants), design frequencies, specs.
    loop : qft.loop.ContinuousLoop
        The loop to certify (``controller`` and optional ``prefilter`` expressions).
    specs : iterable of qft.spec.Spec or str, optional
        The specs (or their labels) to certify; default all.
    tracking_band : bool
        Tracking is checked on its band ``[min, max]`` of the spec's design
        frequencies (the checker's convention, default), else on ``(0, inf)``.
        A weight spec restricted to some design frequencies uses that band.
    max_spread_pairs : int
        Tracking without a prefilter is certified on every ordered plant pair
        when there are at most this many pairs; otherwise its verdict is not
        certified (``certified=False``, ``passed=False``).

    Returns
    -------
    tuple of AxisVerdict
        One verdict per spec, in order.

    Raises
    ------
    ValueError
        A plant, the controller, the prefilter or a weight has a dead time
        (not a rational function: use the Nyquist-based test for delays).

    Example
    -------
    >>> problem, design = qft.load("specs/pitch.yaml")          # doctest: +SKIP
    >>> [v.passed for v in certify_whole_axis(problem, design.loop())]   # doctest: +SKIP
    [False, True, True]
    """
    m = _w0_exponent(problem)
    scale = 2.0 ** m                                  # omega = scale * nu, x = nu^2

    def point(omega):
        return 1j * omega / scale

    def to_omega(x):
        return scale * math.sqrt(x) if math.isfinite(x) else math.inf

    def freq_of(roots):
        return scale * np.r_[np.abs(roots), np.abs(roots.imag)]

    C = _rational(loop.controller, "the controller")
    Nc, Dc = _exact_pair(C.num, C.den, m, "s")
    n_plants = problem.plant.n_plants
    br = problem.plant.batch_rational() if hasattr(problem.plant, "batch_rational") else None
    batched = br is not None and not np.any(br.delay) and np.all(br.regular)
    exact_plants: dict[int, tuple[list[int], list[int]]] = {}

    def exact_plant(i):
        p = exact_plants.get(i)
        if p is None:
            if br is not None and batched:
                # every plant's rational form at once (the same coefficients as plant.rational(i))
                p = _exact_pair(br.num[i], br.den[i], m, "s")
            else:
                P = _rational_plant(problem.plant.rational(i), i)
                p = _exact_pair(P.num, P.den, m, "s")
            exact_plants[i] = p
        return p

    F = None
    Fr = None
    if getattr(loop, "prefilter", None) is not None:
        Fr = _rational(loop.prefilter, "the prefilter")
        F = _exact_pair(Fr.num, Fr.den, m, "s")
    screen = None
    if br is not None and batched and n_plants >= SCREEN_MIN_PLANTS:
        # the float rows of the error-bounded screen (the same coefficients, scaled exactly)
        fNc, fDc = _float_rows(C.num, C.den, m)
        fNp, fDp = _float_rows(br.num, br.den, m)
        screen = {"Nc": fNc, "Dc": fDc, "Np": fNp, "Dp": fDp}
        if Fr is not None:
            screen["Fn"], screen["Fd"] = _float_rows(Fr.num, Fr.den, m)
        seeds = _closed_loop_seeds(screen, n_plants)
    else:
        plants = [exact_plant(i) for i in range(n_plants)]

    def screened(spec, wparts, tests_of, span, lo_x, hi_x):
        x_lo = 0.0 if span[0] == 0 else float(np.nextafter((span[0] / scale) ** 2, 0.0))
        x_hi = math.inf if not math.isfinite(span[1]) else float(np.nextafter((span[1] / scale) ** 2, math.inf))
        g_lo = span[0] if span[0] > 0 else scale * 2.0 ** -20
        g_hi = span[1] if math.isfinite(span[1]) else scale * 2.0 ** 20
        omega = np.geomspace(g_lo, g_hi, int(12 * math.log10(g_hi / g_lo)) + 2) if g_hi > g_lo else np.array([g_lo])
        x_grid = (omega / scale) ** 2
        x_seeds = np.clip(seeds, x_grid[0], x_grid[-1])

        def decide(t):
            return _decide(t, _Evaluator(t, point, freq_of), _abs2_jw, lo_x, hi_x, to_omega, span)

        kinds = _screen_tests(spec, screen, wparts)
        results, n_screened, n_refuted = _screened_results(kinds, tests_of, decide, x_lo, x_hi, x_grid, x_seeds)
        total = len(kinds) * n_plants
        n_failed = sum(1 for r in results if not r["passed"])
        if n_failed:
            # a FAIL: say what was decided exactly and where the reported worst point comes from
            note = (f"; FAIL confirmed exactly: {n_failed} of the {len(results)} tests decided by Sturm are violated; "
                    f"those {len(results)} include the {min(SCREEN_WORST, total)} of lowest float margin over all "
                    f"{total} tests (a float search per plant), and the worst point reported is the least refined "
                    f"float margin among the violated ones; {n_screened} tests proven by the error-bounded float "
                    f"screen, {n_refuted} shown negative by it, the other {total - n_screened - len(results)} not "
                    f"decided exactly (the spec fails whatever they give)")
        else:
            note = f"; {n_screened} of {total} tests proven by the error-bounded float screen, {len(results)} by Sturm"
            if n_refuted:
                note += f" ({n_refuted} shown negative by the screen)"
        return results, note

    def x_of(omega):
        return (Fraction(omega) / Fraction(2) ** m) ** 2

    verdicts = []
    for spec in _resolve_specs(problem, specs):
        if spec.type == _TRACKING:
            span = _band(problem, spec) if tracking_band else (0.0, math.inf)
        elif spec.frequencies is not None:
            span = _band(problem, spec)
        else:
            span = (0.0, math.inf)
        lo_x = x_of(span[0])
        hi_x = None if not math.isfinite(span[1]) else x_of(span[1])
        results = []
        if spec.type in _WEIGHT_TYPES:
            W = _rational(spec.weight, f"the weight of {spec.label}")
            Wp = _exact_pair(W.num, W.den, m, "s")
            note = ""
            if screen is not None:
                results, note = screened(spec, _float_rows(W.num, W.den, m), lambda i, s=spec, w=Wp: _tests_for(
                    s, (Nc, Dc, *exact_plant(i), i), w, None, None, None), span, lo_x, hi_x)
            else:
                for i, (Np, Dp) in enumerate(plants):
                    for t in _tests_for(spec, (Nc, Dc, Np, Dp, i), Wp, None, None, None):
                        results.append(_decide(t, _Evaluator(t, point, freq_of), _abs2_jw, lo_x, hi_x, to_omega,
                                               span))
            method = (f"Sturm sequence of |Wn|^2|B|^2 - |Wd|^2|A|^2 in x = (w/w0)^2, w0 = 2^{m} rad/s, "
                      f"exact integer arithmetic, {n_plants} plants{note}")
        elif spec.type == _TRACKING:
            TL = _rational(spec.lower, f"{spec.label}.lower")
            TU = _rational(spec.upper, f"{spec.label}.upper")
            TLp, TUp = _exact_pair(TL.num, TL.den, m, "s"), _exact_pair(TU.num, TU.den, m, "s")
            band_txt = "on the band [min, max] of its design frequencies" if tracking_band else "on (0, inf)"
            if F is not None:
                note = ""
                if screen is not None:
                    wparts = (_float_rows(TL.num, TL.den, m), _float_rows(TU.num, TU.den, m))
                    results, note = screened(spec, wparts, lambda i, s=spec, lo=TLp, up=TUp: _tests_for(
                        s, (Nc, Dc, *exact_plant(i), i), F, lo, up, None), span, lo_x, hi_x)
                else:
                    for i, (Np, Dp) in enumerate(plants):
                        for t in _tests_for(spec, (Nc, Dc, Np, Dp, i), F, TLp, TUp, None):
                            results.append(_decide(t, _Evaluator(t, point, freq_of), _abs2_jw, lo_x, hi_x, to_omega,
                                                   span))
                method = (f"TL <= |F T| <= TU {band_txt}: Sturm sequences of two polynomials in "
                          f"x = (w/w0)^2, w0 = 2^{m} rad/s, exact integer arithmetic, {n_plants} plants{note}")
            else:
                n_pairs = n_plants * (n_plants - 1)
                if n_pairs > max_spread_pairs:
                    verdicts.append(AxisVerdict(spec.label, spec.type, False, False, math.nan, math.nan,
                                                math.nan, math.nan, -1, span,
                                                f"spread not certified (pairwise test skipped: {n_pairs} pairs "
                                                f"> {max_spread_pairs})", certified=False))
                    continue
                TLn, TLd = TLp
                TUn, TUd = TUp
                NB = [(_mul(Nc, Np), _add(_mul(Dc, Dp), _mul(Nc, Np)))
                      for Np, Dp in (exact_plant(i) for i in range(n_plants))]
                for i, (Ni, Bi) in enumerate(NB):
                    for k, (Nk, Bk) in enumerate(NB):
                        if i == k:
                            continue
                        t = _Test([Ni, Bk], [Bi, Nk], [TUn, TLd], [TUd, TLn], True, i)
                        results.append(_decide(t, _Evaluator(t, point, freq_of), _abs2_jw, lo_x, hi_x, to_omega, span))
                method = (f"spread |T_i|/|T_k| <= |TU|/|TL| {band_txt} for all {n_pairs} ordered plant pairs "
                          f"(no prefilter): Sturm sequences in x = (w/w0)^2, exact integer arithmetic")
        else:
            raise ValueError(f"{spec.label}: unknown spec type {spec.type!r}; valid: "
                             f"{', '.join(_WEIGHT_TYPES + (_TRACKING,))}")
        verdicts.append(_verdict(spec, results, span, method))
    return tuple(verdicts)


def _rational_plant(P, i):
    if P.delay:
        raise ValueError(f"plant {i} has a dead time (exp(-{P.delay:g} s)): the whole-axis certificate "
                         f"covers rational (delay-free) loops only")
    return P


def _verdict(spec, results, span, method, near_db: float = 1.0) -> AxisVerdict:
    """Aggregate the tests of one spec: exact verdict, refined worst point over the tests near the worst."""
    passed = all(r["passed"] for r in results)
    pool = [r for r in results if r["passed"] == passed]
    floor = min(r["coarse"] for r in pool)
    near = [r for r in pool if r["coarse"] <= floor + near_db]
    zoomed: list[tuple[float, float] | None]
    if len(near) > 1 and all(r["ev"].point is near[0]["ev"].point for r in near):
        zoomed = _zoom_many([r["ev"] for r in near], [r["cand"] for r in near], [r["m"] for r in near])
    else:
        zoomed = [None] * len(near)
    best = None
    for r, z in zip(near, zoomed):
        margin, omega = _finish(r, z)
        if best is None or margin < best[0]:
            best = (margin, omega, r)
    assert best is not None
    margin, omega, worst = best
    equality = passed and margin <= EQUALITY_TOL_DB and any(r["touching"] or r["zero"] for r in results)
    value, limit = _value_limit(worst["ev"], omega)
    return AxisVerdict(spec.label, spec.type, passed, equality, value, limit, float(margin), float(omega),
                       int(worst["plant"]), (float(span[0]), float(span[1])), method, True, worst["violations"])


# --------------------------------------------------------------------------
# discrete loops
def certify_discrete(problem, Cd_num, Cd_den, dt: float, specs=None) -> tuple[AxisVerdict, ...]:
    """Certify a discrete controller ``Cd(z)`` with the ZOH-discretized plants, on ``0 <= w <= pi/dt``.

    ``L(z) = Cd(z) Pd(z)``, ``Pd`` the zero-order-hold equivalent of each plant
    (python-control ``sample_system(P, dt, 'zoh')``).  With ``c = cos(w dt)``,
    ``|p(e^{j w dt})|^2`` is a polynomial in ``c``; the sign test runs on
    ``c in [-1, 1]`` exactly (for the float coefficients the discretization
    returns).  This certifies the loop *at the sample instants* (the discrete
    equivalent), not the intersample response of the hybrid loop.

    A spec whose weight depends on frequency compares ``|W(j w)|`` (not a
    polynomial in ``cos(w dt)``) and tracking (``TL``, ``TU`` in ``s``) are not
    certified here: their verdicts say ``certified=False`` (``passed=False``).

    Parameters
    ----------
    problem : qft.spec.Problem
    Cd_num, Cd_den : array_like
        The controller's coefficients in ``z``, highest power first.
    dt : float
        Sample time, s.
    specs : iterable of Spec or str, optional

    Returns
    -------
    tuple of AxisVerdict
    """
    import control

    dt = float(dt)
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt!r}")
    w_nyq = math.pi / dt
    span = (0.0, w_nyq)

    def point(omega):
        return np.exp(1j * np.asarray(omega) * dt)

    def to_omega(c):
        return math.acos(min(1.0, max(-1.0, c))) / dt

    def freq_of(roots):
        return np.abs(np.angle(roots)) / dt

    Nc, Dc = _exact_pair(np.atleast_1d(Cd_num), np.atleast_1d(Cd_den), 0, "z")
    plants = []
    for i in range(problem.plant.n_plants):
        P = _rational_plant(problem.plant.rational(i), i)
        Pd = control.sample_system(control.tf(P.num, P.den), dt, "zoh")
        num, den = np.asarray(Pd.num[0][0], dtype=float), np.asarray(Pd.den[0][0], dtype=float)
        plants.append(_exact_pair(num, den, 0, "z"))
    verdicts = []
    for spec in _resolve_specs(problem, specs):
        W = spec.weight.rational() if spec.weight is not None else None
        if spec.type not in _WEIGHT_TYPES or W is None or not W.is_constant:
            why = "tracking (TL, TU are s-domain)" if spec.type == _TRACKING else \
                "a frequency-dependent weight |W(jw)| is not a polynomial in cos(w dt)"
            verdicts.append(AxisVerdict(spec.label, spec.type, False, False, math.nan, math.nan, math.nan,
                                        math.nan, -1, span, f"not certified: {why}", certified=False))
            continue
        Wp = _exact_pair(W.num, W.den, 0, "z")
        results = []
        for i, (Np, Dp) in enumerate(plants):
            for t in _tests_for(spec, (Nc, Dc, Np, Dp, i), Wp, None, None, None):
                results.append(_decide_discrete(t, _Evaluator(t, point, freq_of), to_omega, span))
        method = (f"Sturm sequence of |W|^2|B|^2 - |A|^2 in c = cos(w dt) on [-1, 1] (Chebyshev form), "
                  f"ZOH plants at dt = {dt:g} s, exact integer arithmetic; sample instants only, "
                  f"not the intersample response")
        verdicts.append(_verdict(spec, results, span, method))
    return tuple(verdicts)


def _decide_discrete(t, ev, to_omega, span):
    r = _decide(t, ev, _abs2_unit_circle, Fraction(-1), Fraction(1), to_omega, span, linear=2001)
    r["ends"] = []                                    # the span [0, pi/dt] is closed: no limits
    r["violations"] = tuple(sorted(tuple(sorted(v)) for v in r["violations"]))
    return r
