"""Element lists of the interactive shaper: factoring, texts, typed values.

The page edits a controller (and a prefilter) as a list of
:class:`qft.controller.Element` (the spec's own element language); a factor
that the language cannot write (a right-half-plane real root, a dead time)
stays one ``expression`` element holding its text.  Nothing here imports
Bokeh.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..controller import ELEMENTS, Element
from ..errors import ExpressionError, QFTError
from ..expr import Expression
from ..limits import MAX_ELEMENT_VALUE, MAX_EXPONENT, MIN_ELEMENT_VALUE

__all__ = ["ShapeEditError", "EXPRESSION", "KINDS", "element_text", "filter_text", "factor",
           "parse_value", "default_element", "POSITIVE_FIELDS", "primary_frequency_field"]

#: The pseudo-element holding a factor as expression text (``values = (text,)``).
EXPRESSION = "expression"
#: Element kinds the page offers, in the order of its menu.
KINDS = tuple(ELEMENTS) + (EXPRESSION,)
#: Fields that are frequencies in rad/s (> 0, log sliders, dragged along the loop).
POSITIVE_FIELDS = frozenset({"w", "wn", "zero", "pole"})
_INTEGER_FIELDS = frozenset({"n"})
#: Relative tolerance of the factored form against the expression it came from.
FACTOR_RTOL = 1e-7


class ShapeEditError(QFTError, ValueError):
    """An edit the page refuses: the message says what and why (the state is unchanged)."""


def element_text(e: Element) -> str:
    """Expression text of one element (an ``expression`` element's text in parentheses)."""
    if e.kind == EXPRESSION:
        return f"({e.values[0]})"
    return e.text()


def filter_text(elements: Sequence[Element]) -> str:
    """The product of ``elements`` as expression text (``1`` for none): what the spec loader builds."""
    return "*".join(element_text(e) for e in elements) or "1"


def fields(kind: str) -> tuple[str, ...]:
    """Field names of ``kind`` (``("text",)`` for an expression element)."""
    return ("text",) if kind == EXPRESSION else ELEMENTS[kind]


def primary_frequency_field(kind: str) -> int | None:
    """Index of the field a drag along the loop moves (a frequency), or None (gain: vertical drag)."""
    for j, f in enumerate(fields(kind)):
        if f in POSITIVE_FIELDS:
            return j
    return None


def parse_value(kind: str, field: str, text: str | float) -> float | int | str:
    """A typed field value, through the whitelist parser (never ``eval``).

    Parameters
    ----------
    kind, field : str
        The element kind and the field name (units: rad/s for ``w``,
        ``wn``, ``zero``, ``pole``; ratios for ``zeta``; integer orders ``n``).
    text : str or float
        What the user typed: a number or a constant expression (``2*6.5``).

    Returns
    -------
    float, int or str
        The value (an ``expression`` element's text, validated as a rational
        function of ``s``).

    Raises
    ------
    ShapeEditError
        Naming the field and the reason.

    Example
    -------
    >>> parse_value("real_zero", "w", "2*3")
    6.0
    """
    where = f"{kind}.{field}"
    if kind == EXPRESSION:
        try:
            expr = Expression.parse(str(text), allowed_names=())
            expr.rational()
        except ExpressionError as exc:
            raise ShapeEditError(f"{where}: {exc}") from None
        return expr.text
    try:
        expr = Expression.parse(text if isinstance(text, str) else float(text), allowed_names=())
        r = expr.rational()
    except (ExpressionError, ValueError, OverflowError) as exc:
        raise ShapeEditError(f"{where}: {exc}") from None
    if not r.is_constant:
        raise ShapeEditError(f"{where}: expected a number, got an expression in s: {str(text)[:60]!r}")
    value = float(r.value)
    if not math.isfinite(value):
        raise ShapeEditError(f"{where}: expected a finite number, got {str(text)[:60]!r}")
    if field in _INTEGER_FIELDS:
        if value != int(value) or not 1 <= value <= MAX_EXPONENT:
            raise ShapeEditError(f"{where}: expected a whole number from 1 to {MAX_EXPONENT}, got {value:g}")
        return int(value)
    if field in POSITIVE_FIELDS and value <= 0:
        raise ShapeEditError(f"{where}: must be > 0 rad/s, got {value:g}")
    if abs(value) > MAX_ELEMENT_VALUE or (field in POSITIVE_FIELDS and value < MIN_ELEMENT_VALUE):
        raise ShapeEditError(f"{where}: must lie within [{MIN_ELEMENT_VALUE:g}, {MAX_ELEMENT_VALUE:g}] in "
                             f"magnitude, got {value:g}")
    if kind == "gain" and value == 0:
        raise ShapeEditError(f"{where}: a zero gain opens the loop")
    return value


def default_element(kind: str, omega_rad_s: float = 10.0) -> Element:
    """A new element of ``kind`` with its corner at ``omega_rad_s`` (rad/s) and unit DC gain."""
    w = float(omega_rad_s)
    defaults: dict[str, tuple] = {
        "gain": (1.0,), "integrator": (1,), "differentiator": (1,), "real_zero": (w,), "real_pole": (w,),
        "complex_zero": (w, 0.5), "complex_pole": (w, 0.5), "lead_lag": (w / 3.0, w * 3.0),
        "notch": (w, 0.05, 0.5), "pid": (1.0, 0.1, 0.1), "pidd2": (0.01, 0.1, 1.0, 0.1), EXPRESSION: ("1",),
    }
    if kind not in defaults:
        raise ShapeEditError(f"unknown element {kind!r}; valid elements: {', '.join(KINDS)}")
    return Element(kind, defaults[kind])


def _trim_leading(p: np.ndarray) -> np.ndarray:
    nz = np.flatnonzero(p != 0)
    return p[nz[0]:] if nz.size else np.zeros(1)


def _trailing_zeros(p: np.ndarray) -> int:
    nz = np.flatnonzero(p != 0)
    return int(p.size - 1 - nz[-1]) if nz.size else 0


def _merge_repeated(roots: np.ndarray, rel: float = 1e-5) -> np.ndarray:
    """Roots closer than ``rel`` (relative) replaced by their mean: a repeated root splits in ``np.roots``
    by ~sqrt(eps) while the mean of the split pair is accurate to ~eps."""
    left = list(np.asarray(roots, dtype=complex))
    out: list[complex] = []
    while left:
        a = left.pop(0)
        group = [a] + [z for z in left if abs(z - a) <= rel * max(abs(a), abs(z))]
        left = [z for z in left if abs(z - a) > rel * max(abs(a), abs(z))]
        mean = complex(sum(group) / len(group))
        if abs(mean.imag) <= 1e-9 * abs(mean) and all(abs(z.imag) <= rel * abs(z) for z in group):
            mean = complex(mean.real, 0.0)
        out += [mean] * len(group)
    return np.array(out, dtype=complex)


def _root_elements(roots: np.ndarray, zero: bool) -> list[Element] | None:
    """Unit-DC factors for ``roots`` (none at the origin), or None when one has no element form."""
    out: list[Element] = []
    tol = 1e-9
    for z in _merge_repeated(roots):
        if abs(z.imag) <= tol * abs(z):
            if z.real >= 0:
                return None                       # a right-half-plane real root: no element writes it
            out.append(Element("real_zero" if zero else "real_pole", (float(-z.real),)))
        elif z.imag > 0:
            wn = float(abs(z))
            out.append(Element("complex_zero" if zero else "complex_pole", (wn, float(-z.real / wn))))
    return out


def factor(expr: Expression) -> tuple[Element, ...]:
    """``expr`` as elements: gain, integrator/differentiator, real and complex zeros and poles.

    The gain element carries the low-frequency gain (every other element has
    unit DC gain), so ``filter_text(factor(e))`` equals ``e`` within
    :data:`FACTOR_RTOL` on a frequency sweep; where it does not (a
    right-half-plane real root, a dead time, an ill-conditioned factorization)
    the expression is kept whole as one ``expression`` element.

    Example
    -------
    >>> [(e.kind, e.values) for e in factor(Expression.parse("2.6*(s/2 + 1)/s"))]
    [('gain', (2.6,)), ('integrator', (1,)), ('real_zero', (2.0,))]
    """
    whole = (Element(EXPRESSION, (expr.text,)),)
    try:
        r = expr.rational()
    except ExpressionError as exc:
        raise ShapeEditError(str(exc)) from None
    if r.delay:
        return whole
    num, den = _trim_leading(np.asarray(r.num, float)), _trim_leading(np.asarray(r.den, float))
    nz, nd = _trailing_zeros(num), _trailing_zeros(den)
    num_c, den_c = num[:num.size - nz], den[:den.size - nd]
    if num_c[-1] == 0 or den_c[-1] == 0:
        return whole
    k = float(num_c[-1] / den_c[-1])
    elems: list[Element] = [Element("gain", (k,))]
    net = nd - nz
    if net > 0:
        elems.append(Element("integrator", (net,)))
    elif net < 0:
        elems.append(Element("differentiator", (-net,)))
    zeros = _root_elements(np.roots(num_c), True) if num_c.size > 1 else []
    poles = _root_elements(np.roots(den_c), False) if den_c.size > 1 else []
    if zeros is None or poles is None:
        return whole
    elems += sorted(zeros, key=_corner) + sorted(poles, key=_corner)
    # values rounded to 10 significant digits where that changes the response by less than the tolerance
    rounded = [Element(e.kind, tuple(v if isinstance(v, int) else float(f"{v:.10g}") for v in e.values))
               for e in elems]
    for cand in (rounded, elems):
        if _same(expr, cand):
            return tuple(cand)
    return whole


def _same(expr: Expression, elems: list[Element]) -> bool:
    try:
        rebuilt = Expression.parse(filter_text(elems), allowed_names=())
    except ExpressionError:
        return False
    w = np.geomspace(1e-3, 1e4, 57)
    a, b = np.asarray(expr.freqresp(w)), np.asarray(rebuilt.freqresp(w))
    with np.errstate(all="ignore"):
        return bool(np.all(np.abs(a - b) <= FACTOR_RTOL * np.abs(a) + 1e-300))


def _corner(e: Element) -> float:
    return float(e.values[0])
