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

from dataclasses import dataclass

import numpy as np

from . import expr as _e

__all__ = ["BatchRational", "BatchUnsupportedError", "batch_rational", "polymul_rows", "polyval_rows"]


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
