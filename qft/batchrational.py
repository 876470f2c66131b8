"""Every plant of a set as a rational function at once: coefficient arrays ``(n_plants, degree + 1)``.

:meth:`qft.expr.Expression.rational` builds one plant's ``num / den *
exp(-tau s)`` from the expression tree with scalar parameters (about a
millisecond each).  :func:`batch_rational` walks the same tree once with the
parameter *arrays*, doing the same operations (sums, products, integer powers,
inverses, constant exponentials, a dead time) on coefficient arrays with a
leading plant axis, so a 10^4-plant set costs about what one plant did.  Rows
keep a common width: a plant whose leading coefficient is zero is reported by
``regular`` (its true degree is lower) and callers treat it one by one.

Anything the batch walk does not reproduce exactly as the scalar walk would
(dead times that differ between terms of a sum, a non-constant exponent, a
non-finite coefficient) raises :class:`BatchUnsupportedError`; callers then fall
back to :meth:`qft.expr.Expression.rational` plant by plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import expr as _e

__all__ = ["BatchRational", "BatchUnsupportedError", "batch_rational", "polymul_rows", "polyval_rows",
           "rows_to_validate"]


class BatchUnsupportedError(Exception):
    """The expression needs the per-plant path (the message says why)."""


@dataclass(frozen=True)
class BatchRational:
    """``num[i](s) / den[i](s) * exp(-delay[i] s)`` for every plant ``i`` (highest power first)."""

    num: np.ndarray
    den: np.ndarray
    delay: np.ndarray

    @property
    def regular(self) -> np.ndarray:
        """Plants whose leading numerator and denominator coefficients are non-zero (full degree)."""
        return (self.num[:, 0] != 0) & (self.den[:, 0] != 0)


def polymul_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise polynomial products of ``(n, p)`` and ``(n, q)`` coefficient arrays (highest power first).

    Example
    -------
    >>> polymul_rows(np.array([[1.0, 1.0], [1.0, 2.0]]), np.array([[1.0, -1.0], [1.0, 0.0]])).tolist()
    [[1.0, 0.0, -1.0], [1.0, 2.0, 0.0]]
    """
    n = max(a.shape[0], b.shape[0])
    p, q = a.shape[1], b.shape[1]
    out = np.zeros((n, p + q - 1), dtype=np.result_type(a, b))
    for j in range(q):
        out[:, j:j + p] += a * b[:, j:j + 1]
    return out


def polyval_rows(c: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``c[i](x[j])`` for coefficient rows ``(n, p)`` and points ``(m,)``: ``(n, m)``, by Horner.

    Example
    -------
    >>> polyval_rows(np.array([[1.0, 0.0, -1.0]]), np.array([2.0, 3.0])).tolist()
    [[3.0, 8.0]]
    """
    out = np.broadcast_to(c[:, :1], (c.shape[0], x.size)).astype(np.result_type(c, x, float))
    for k in range(1, c.shape[1]):
        out = out * x[None, :] + c[:, k:k + 1]
    return out


def _trim_rows(p):
    """Drop leading columns that are zero for every plant (the scalar walk trims per plant)."""
    nz = np.flatnonzero(np.any(p != 0, axis=0))
    return p[:, nz[0]:] if nz.size else np.zeros((p.shape[0], 1))


def _pad(p, width):
    return p if p.shape[1] == width else np.c_[np.zeros((p.shape[0], width - p.shape[1])), p]


def _add(x, y):
    if np.any(x[2] != y[2]):
        raise BatchUnsupportedError("a sum of terms with different dead times")
    num_a, num_b = polymul_rows(x[0], y[1]), polymul_rows(y[0], x[1])
    w = max(num_a.shape[1], num_b.shape[1])
    return _trim_rows(_pad(num_a, w) + _pad(num_b, w)), _trim_rows(polymul_rows(x[1], y[1])), x[2]


def _mul(x, y):
    return _trim_rows(polymul_rows(x[0], y[0])), _trim_rows(polymul_rows(x[1], y[1])), x[2] + y[2]


def _inv(x):
    if np.any(x[2] != 0) or not np.all(np.any(x[0] != 0, axis=1)):
        raise BatchUnsupportedError("an inverse of a dead time or of zero")
    return x[1], x[0], x[2]


def _const(v, n):
    v = np.broadcast_to(np.asarray(v, dtype=float), (n,))
    return v[:, None].copy(), np.ones((n, 1)), np.zeros(n)


def _is_const(x):
    return x[0].shape[1] == 1 and x[1].shape[1] == 1 and not np.any(x[2])


def _walk(node, env, n):
    if isinstance(node, _e._Num):
        return _const(node.value, n)
    if isinstance(node, _e._Name):
        if node.name == "s":
            return np.tile([[1.0, 0.0]], (n, 1)), np.ones((n, 1)), np.zeros(n)
        return _const(env[node.name], n)
    if isinstance(node, _e._Neg):
        x = _walk(node.arg, env, n)
        return -x[0], x[1], x[2]
    if isinstance(node, _e._Exp):
        arg = _walk(node.arg, env, n)
        if _is_const(arg):
            return _const(np.exp(arg[0][:, 0] / arg[1][:, 0]), n)
        if not np.any(arg[2]) and arg[1].shape[1] == 1 and arg[0].shape[1] == 2 and not np.any(arg[0][:, 1]):
            tau = -arg[0][:, 0] / arg[1][:, 0]
            if np.all(tau >= 0):
                return np.ones((n, 1)), np.ones((n, 1)), tau.astype(float)
        raise BatchUnsupportedError("exp() of something else than a constant or a dead time")
    if isinstance(node, _e._Chain):
        out = _walk(node.first, env, n)
        for op, sub in node.rest:
            right = _walk(sub, env, n)
            if op == "+":
                out = _add(out, right)
            elif op == "-":
                out = _add(out, (-right[0], right[1], right[2]))
            elif op == "*":
                out = _mul(out, right)
            else:
                out = _mul(out, _inv(right))
        return out
    if isinstance(node, _e._Bin):
        left, right = _walk(node.left, env, n), _walk(node.right, env, n)
        if not _is_const(right):
            raise BatchUnsupportedError("a non-constant exponent")
        b = right[0][:, 0] / right[1][:, 0]
        if np.any(b != b[0]):
            raise BatchUnsupportedError("exponents that differ between plants")
        b0 = float(b[0])
        if _is_const(left):
            return _const(np.power(left[0][:, 0] / left[1][:, 0], b0), n)
        if b0 != round(b0) or abs(b0) > 64:
            raise BatchUnsupportedError("a non-integer or large power")
        out = _const(1.0, n)
        for _ in range(abs(int(b0))):
            out = _mul(out, left)
        return out if b0 >= 0 else _inv(out)
    raise BatchUnsupportedError(f"node {type(node).__name__}")


def batch_rational(expression: _e.Expression, values: np.ndarray, names: tuple[str, ...]) -> BatchRational:
    """Rational forms of ``expression`` for every row of parameter ``values``.

    Parameters
    ----------
    expression : qft.expr.Expression
        A plant (or any) expression in ``s`` and the parameter names.
    values : np.ndarray, shape (n, n_parameters)
        Parameter values, one row per plant.
    names : tuple of str
        Parameter names, in column order of ``values``.

    Returns
    -------
    BatchRational
        Coefficient arrays with a common width and per-plant dead times (s).

    Raises
    ------
    BatchUnsupportedError
        When the per-plant path is needed (see the module docstring).

    Example
    -------
    >>> e = _e.Expression.parse("k/(s*(tau*s + 1))")
    >>> b = batch_rational(e, np.array([[2.0, 0.5], [1.0, 0.1]]), ("k", "tau"))
    >>> b.num.tolist(), b.den.tolist()
    ([[2.0], [1.0]], [[0.5, 1.0, 0.0], [0.1, 1.0, 0.0]])
    """
    values = np.asarray(values, dtype=float)
    n = values.shape[0]
    env = {name: values[:, i] for i, name in enumerate(names)}
    with np.errstate(all="ignore"):
        num, den, delay = _walk(expression.tree, env, n)
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den)) and np.all(np.isfinite(delay))):
        raise BatchUnsupportedError("a non-finite coefficient")
    return BatchRational(num, den, np.asarray(delay, dtype=float))


# --------------------------------------------------------------------------
# which plants the per-plant rational form could refuse (spec validation)
_U = 2.0 ** -53                 # unit roundoff of binary64
_SMALL, _LARGE = 2.0 ** -500, 2.0 ** 500


class _DeclinedError(Exception):
    """The expression is outside what :func:`rows_to_validate` can reason about: validate every plant."""


class _Node:
    """One subexpression for every plant: ``num / den`` rows (highest power first) with error bounds.

    ``nM``, ``dM``: the same products and sums on the moduli of the inputs; ``nd``, ``dd``: the most
    roundings any monomial went through; ``same``: the values are bit for bit the scalar walk's
    (every product had a one-coefficient factor, every sum two aligned terms, every input a float
    both walks share), so the node is an exact input of what follows (depth 0).
    """

    __slots__ = ("nv", "nM", "nd", "dv", "dM", "dd", "same")

    def __init__(self, nv, nM, nd, dv, dM, dd, same):
        self.nv, self.nM, self.nd, self.dv, self.dM, self.dd, self.same = nv, nM, nd, dv, dM, dd, same
        if same:
            self.nM, self.dM, self.nd, self.dd = np.abs(nv), np.abs(dv), 0, 0

    @property
    def is_const(self):
        return self.nv.shape[1] == 1 and self.dv.shape[1] == 1


def _gamma(depth):
    g = depth * _U
    return g / (1.0 - g) * (1.0 + 1e-9)


def _leading_zeros(v):
    """Per row, how many leading (highest-power) coefficients are exactly zero."""
    nz = v != 0
    return np.where(nz.any(axis=1), np.argmax(nz, axis=1), v.shape[1] - 1)


def rows_to_validate(expression: _e.Expression, values: np.ndarray, names: tuple[str, ...]) -> np.ndarray | None:
    """The plants whose :meth:`~qft.expr.Expression.rational` might raise; None: possibly any of them.

    Every other row is proven to pass the per-plant walk (:func:`qft.expr._rational` and the checks of
    :meth:`~qft.expr.Expression.rational`) without building it: so a spec's plant validation needs the
    per-plant walk on the returned rows only, with the same first error in row order.

    Proof sketch.  The batch walk does the scalar walk's operations on rows; the two differ only in
    the order of the sums inside a polynomial product (and in dropping leading zero columns common to
    all rows, which changes no value).  For every coefficient both computed values lie within
    ``gamma_depth M`` of the exact one (``M`` the same computation on moduli; Higham, lemma 3.1, any
    summation order) as long as no product leaves the normal range.  A row is returned when any
    coefficient of any subexpression or input is not clearly nonzero (``M > 0`` and ``|v| <= 4 gamma M``)
    or lies outside ``[2^-500, 2^500]``: on the other rows both walks have the same zero pattern (so the
    same degrees, trims and divisions by zero), each coefficient within a factor 1/4 of the exact one
    and every product normal and finite.  Constants (one coefficient) that the walk folds (``exp``,
    powers of constants, exponents) are bit for bit the scalar walk's, or the function declines
    (None).  The checks then decided per row, as the scalar walk would: a parameter not finite, a
    division by zero (all-zero numerator), ``0^b`` with ``b < 0``, a non-finite power or ``exp``, a
    non-integer or too large exponent, an intermediate degree above ``MAX_DEGREE``, and the final
    ``MAX_COEFFICIENT`` (a row within the two walks' difference of it is returned).  A sum with an
    all-zero term (the scalar walk returns the other term unchanged: another representation) returns
    the row.  Dead times (``exp`` of a non-constant), missing names and anything else decline.

    Example
    -------
    >>> e = _e.Expression.parse("k/(s*(s + a))")
    >>> rows_to_validate(e, np.array([[1.0, 2.0], [1.0, 0.0], [np.inf, 1.0]]), ("k", "a")).tolist()
    [1, 2]

    (row 1: ``s + 0`` has an all-zero term, so it is left to the per-plant walk, which accepts it;
    row 2: ``k = inf``, which it refuses.)
    """
    from .limits import MAX_COEFFICIENT, MAX_DEGREE, MAX_EXPONENT

    values = np.asarray(values, dtype=float)
    n = values.shape[0]
    env = {name: values[:, i] for i, name in enumerate(names)}
    bad = np.zeros(n, dtype=bool)

    def leaf(v):
        v = np.asarray(v, dtype=float)[:, None]
        a = np.abs(v[:, 0])
        bad[...] |= (a != 0) & ~((a >= _SMALL) & (a <= _LARGE))    # an input whose products could leave the range
        return _Node(v, None, 0, np.ones((n, 1)), None, 0, True)

    def check(node):
        """Flag rows with a coefficient not clearly nonzero or outside the safe range; per-row degree."""
        for v, M, d in ((node.nv, node.nM, node.nd), (node.dv, node.dM, node.dd)):
            a = np.abs(v)
            unclear = (M > 0) & ~(a > 4.0 * _gamma(d) * M)
            out_of_range = ((a != 0) & ((a < _SMALL) | (a > _LARGE))) | (M > _LARGE)
            bad[...] |= np.any(unclear | out_of_range | ~np.isfinite(v) | ~np.isfinite(M), axis=1)
        deg = np.maximum(node.nv.shape[1] - 1 - _leading_zeros(node.nv), node.dv.shape[1] - 1 - _leading_zeros(node.dv))
        bad[...] |= deg > MAX_DEGREE

    def mul(x, y):
        def one(a, aM, ad, b, bM, bd):
            v = polymul_rows(a, b)
            M = polymul_rows(aM, bM)
            return v, M, ad + bd + min(a.shape[1], b.shape[1])
        nv, nM, nd = one(x.nv, x.nM, x.nd, y.nv, y.nM, y.nd)
        dv, dM, dd = one(x.dv, x.dM, x.dd, y.dv, y.dM, y.dd)
        same = x.same and y.same and min(x.nv.shape[1], y.nv.shape[1]) == 1 and min(x.dv.shape[1], y.dv.shape[1]) == 1
        lz = min(int(_leading_zeros(nv).min()), nv.shape[1] - 1), min(int(_leading_zeros(dv).min()), dv.shape[1] - 1)
        return _Node(nv[:, lz[0]:], nM[:, lz[0]:], nd, dv[:, lz[1]:], dM[:, lz[1]:], dd, same)

    def add(x, y):
        # the scalar walk returns the other term when one numerator is all zero (another representation)
        bad[...] |= ~np.any(x.nv != 0, axis=1) | ~np.any(y.nv != 0, axis=1)
        a, aM = polymul_rows(x.nv, y.dv), polymul_rows(x.nM, y.dM)
        b, bM = polymul_rows(y.nv, x.dv), polymul_rows(y.nM, x.dM)
        w = max(a.shape[1], b.shape[1])
        nv, nM = _pad(a, w) + _pad(b, w), _pad(aM, w) + _pad(bM, w)
        nd = max(x.nd + y.dd + min(x.nv.shape[1], y.dv.shape[1]), y.nd + x.dd + min(y.nv.shape[1], x.dv.shape[1])) + 1
        dv, dM = polymul_rows(x.dv, y.dv), polymul_rows(x.dM, y.dM)
        dd = x.dd + y.dd + min(x.dv.shape[1], y.dv.shape[1])
        same = (x.same and y.same and min(x.nv.shape[1], y.dv.shape[1]) == 1 and min(y.nv.shape[1], x.dv.shape[1]) == 1
                and min(x.dv.shape[1], y.dv.shape[1]) == 1 and a.shape[1] == b.shape[1])
        lzn = min(int(_leading_zeros(nv).min()), nv.shape[1] - 1)
        lzd = min(int(_leading_zeros(dv).min()), dv.shape[1] - 1)
        return _Node(nv[:, lzn:], nM[:, lzn:], nd, dv[:, lzd:], dM[:, lzd:], dd, same)

    def inv(x):
        bad[...] |= ~np.any(x.nv != 0, axis=1)                  # division by zero
        return _Node(x.dv, x.dM, x.dd, x.nv, x.nM, x.nd, x.same)

    def const_value(x):
        if not (x.is_const and x.same):
            raise _DeclinedError("a folded constant the two walks may round differently")
        return x.nv[:, 0] / x.dv[:, 0]

    def walk(node):
        if isinstance(node, _e._Num):
            return leaf(np.full(n, node.value))
        if isinstance(node, _e._Name):
            if node.name == "s":
                return _Node(np.tile([[1.0, 0.0]], (n, 1)), None, 0, np.ones((n, 1)), None, 0, True)
            if node.name not in env:
                raise _DeclinedError(f"no value for {node.name}")
            v = env[node.name]
            bad[...] |= ~np.isfinite(v)
            return leaf(np.where(np.isfinite(v), v, 1.0))
        if isinstance(node, _e._Neg):
            x = walk(node.arg)
            return _Node(-x.nv, x.nM, x.nd, x.dv, x.dM, x.dd, x.same)
        if isinstance(node, _e._Exp):
            x = walk(node.arg)
            if not x.is_const:
                raise _DeclinedError("a dead time")
            v = np.exp(const_value(x))
            bad[...] |= ~np.isfinite(v)
            return leaf(np.where(np.isfinite(v), v, 1.0))
        if isinstance(node, _e._Chain):
            out = walk(node.first)
            for op, sub in node.rest:
                right = walk(sub)
                if op == "+":
                    out = add(out, right)
                elif op == "-":
                    out = add(out, _Node(-right.nv, right.nM, right.nd, right.dv, right.dM, right.dd, right.same))
                elif op == "*":
                    out = mul(out, right)
                else:
                    out = mul(out, inv(right))
                check(out)
            return out
        if isinstance(node, _e._Bin):
            left, right = walk(node.left), walk(node.right)
            if not right.is_const:
                raise _DeclinedError("a non-constant exponent")
            b = const_value(right)
            if left.is_const:
                a = const_value(left)
                v = np.power(a, b)
                bad[...] |= ((a == 0) & (b < 0)) | ~np.isfinite(v)
                return leaf(np.where(np.isfinite(v), v, 1.0))
            # one exponent for the batch (the most common); rows with another go to the per-plant walk
            vals, counts = np.unique(b, return_counts=True)
            b0 = float(vals[np.argmax(counts)]) if vals.size else 1.0
            bad[...] |= b != b0
            if not (math.isfinite(b0) and b0 == round(b0)) or abs(b0) > MAX_EXPONENT:
                bad[...] = True
                return left
            out = leaf(np.ones(n))
            for _ in range(abs(int(b0))):
                out = mul(out, left)
                check(out)
            return out if b0 >= 0 else inv(out)
        raise _DeclinedError(f"node {type(node).__name__}")

    try:
        with np.errstate(all="ignore"):
            top = walk(expression.tree)
            check(top)
            near = np.zeros(n, dtype=bool)
            for v, M, d in ((top.nv, top.nM, top.nd), (top.dv, top.dM, top.dd)):
                slack = 2.0 * _gamma(d) * M
                near |= np.any(np.abs(v) + slack >= MAX_COEFFICIENT, axis=1)
            bad |= near
    except _DeclinedError:
        return None
    return np.flatnonzero(bad)
