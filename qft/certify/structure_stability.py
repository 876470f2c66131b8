"""Instability of every polynomial of an interval family by zero exclusion, for the certified structure search.

The interval Routh test (:func:`qft.certify.structure._routh_unstable`)
divides by first-column entries whose enclosures widen quickly over a wide
box: a family that is unstable at every point often escapes it.  This test
proves the same claim for the same family (every real polynomial with
coefficients in ``[lo_k, hi_k]``, independently) another way.

Proof sketch.  Let the leading coefficient's interval exclude 0, so every
member has the same degree ``n``, and let one member ``p*`` have a root with
a positive real part (proved by the point Routh test, with its outward
slack).  The family is a box of coefficient vectors (connected), and the
roots of a polynomial of fixed degree depend continuously on its
coefficients, so the number of roots in the open right half plane is the same
for every member unless some member has a root on the imaginary axis.  If
``0`` is outside the value set ``{p(j w) : p in the family}`` for every
``w >= 0`` (real coefficients: ``-w`` is the conjugate), no member has one, so
every member has as many right-half-plane roots as ``p*``, at least one: every
member is unstable.

The value set at ``j w`` of independent interval coefficients is the
rectangle ``[R_lo(w), R_hi(w)] x w [I_lo(w), I_hi(w)]`` (the real part uses
the even coefficients, the imaginary part the odd ones, each term's sign fixed
by ``j^k``), with ``R_lo`` etc. four fixed real polynomials.  ``0`` is
outside it at every ``w`` of an interval ``[w1, w2]`` (``w1 >= 0``) when one
of them keeps its sign there: a polynomial ``f`` is at least ``sum_k f_k
w_k^k`` with ``w_k = w1`` for ``f_k >= 0`` and ``w2`` otherwise (each power is
increasing in ``w >= 0``), and at most the mirror sum.  Above ``Omega`` the
leading term dominates the part (real for even ``n``, imaginary for odd) it
belongs to: for ``w >= Omega >= 1``, ``|f_n| w^n > sum_{k < n} |f_k| w^{n-2}
>= |sum_{k<n} f_k w^k|`` when ``Omega^2 > sum_{k<n} |f_k| / |f_n|``.  So
``[0, Omega]`` is covered by intervals, each excluded (bisected a few rounds
where needed), else no claim is made.  Every bound is widened by a relative
``1e-12`` of the magnitudes summed (far above the rounding of these short
sums of products of doubles).
"""

from __future__ import annotations

import numpy as np

__all__ = ["zero_exclusion_unstable"]

#: relative slack on every bound (sums of at most ~20 products of doubles err by far less)
_SLACK = 1e-12


def _parts(lo, hi):
    """Ascending ``(R_lo, R_hi, I_lo, I_hi)`` coefficients, ``(4, n)`` (``I`` divided by ``w``) of the family."""
    a_lo, a_hi = lo[::-1], hi[::-1]                   # ascending powers
    n = a_lo.size
    k = np.arange(n)
    sign = np.where((k // 2) % 2 == 0, 1.0, -1.0)     # j^k = (-1)^(k/2) (even), j (-1)^((k-1)/2) (odd)
    t_lo = np.minimum(sign * a_lo, sign * a_hi)
    t_hi = np.maximum(sign * a_lo, sign * a_hi)
    even, odd = k % 2 == 0, k % 2 == 1
    r_lo, r_hi = np.zeros(n), np.zeros(n)
    i_lo, i_hi = np.zeros(n), np.zeros(n)
    r_lo[even], r_hi[even] = t_lo[even], t_hi[even]
    i_lo[k[odd] - 1], i_hi[k[odd] - 1] = t_lo[odd], t_hi[odd]
    return np.stack([r_lo, r_hi, i_lo, i_hi])


def _excluded(parts, w1, w2):
    """Per interval: is 0 outside the value set at every ``w`` of ``[w1, w2]`` (``w1 >= 0``)?

    ``parts``: the ``(4, n)`` ascending coefficients of ``R_lo, R_hi, I_lo, I_hi``, each bounded on
    every interval by the monotone sums of the module docstring (``w^k`` increases on ``w >= 0``).
    """
    k = np.arange(parts.shape[1])
    p1 = (w1[:, None] ** k[None, :])[:, None, :]       # (m, 1, n)
    p2 = (w2[:, None] ** k[None, :])[:, None, :]
    pos = parts >= 0                                    # (4, n)
    a, b = parts * p1, parts * p2                       # (m, 4, n)
    lo = np.where(pos, a, b).sum(axis=2)
    hi = np.where(pos, b, a).sum(axis=2)
    pad = _SLACK * np.abs(b).sum(axis=2) + 1e-300
    return (lo[:, 0] - pad[:, 0] > 0) | (hi[:, 1] + pad[:, 1] < 0) | (lo[:, 2] - pad[:, 2] > 0) | \
        (hi[:, 3] + pad[:, 3] < 0)


_EDGES: dict = {}


def _edges(start: int) -> np.ndarray:
    """``[0, 1e-9, ..., 1]``: ``start`` geometric interval ends (cached), scaled by ``Omega``."""
    e = _EDGES.get(start)
    if e is None:
        e = _EDGES[start] = np.r_[0.0, np.geomspace(1e-9, 1.0, start)]
    return e


def _holds_zero(parts, w) -> bool:
    """Is 0 (nearly) inside the value set at one of the frequencies ``w``?  (An early exit only, never a claim.)"""
    v = (w[:, None] ** np.arange(parts.shape[1])[None, :]) @ parts.T        # (m, 4)
    return bool(np.any((v[:, 0] <= 0) & (v[:, 1] >= 0) & (v[:, 2] <= 0) & (v[:, 3] >= 0)))


def _omega_bound(parts, n):
    """``Omega >= 1`` above which the leading term decides the sign of its part (see the module docstring)."""
    r_lo, r_hi, i_lo, i_hi = parts
    if n % 2 == 0:
        f_lo, f_hi, top = r_lo, r_hi, n
    else:
        f_lo, f_hi, top = i_lo, i_hi, n - 1
    # the bound polynomial on the leading term's side: its sign is the leading interval's (which excludes 0)
    f = f_lo if f_lo[top] > 0 else f_hi
    lead = abs(f[top])
    rest = float(np.abs(f[:top]).sum())
    return max(1.0, float(np.sqrt(rest / lead)) * (1 + 1e-9) + 1e-9)


def zero_exclusion_unstable(lo, hi, member_unstable, rounds: int = 5, start: int = 128,
                            max_intervals: int = 1024) -> bool:
    """Is every real polynomial with coefficients in ``[lo, hi]`` (descending) proved to have a right-half-plane root?

    ``member_unstable(c)``: a proof that the single polynomial ``c``
    (descending, a member of the family) has such a root (e.g. the point
    interval Routh test).  True only on a proof (module docstring); False
    means no claim.

    Example
    -------
    ``(s - 1)(s + 2) = s^2 + s - 2`` with every coefficient +-10 %:

    >>> import numpy as np
    >>> from qft.certify.structure import _routh_unstable
    >>> c = np.array([1.0, 1.0, -2.0])
    >>> zero_exclusion_unstable(0.9 * c - 0.1 * abs(c) + 0.1 * c, c + 0.1 * abs(c),
    ...                         lambda m: _routh_unstable(m, m))
    True
    """
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    while lo.size and lo[0] == 0 and hi[0] == 0:
        lo, hi = lo[1:], hi[1:]
    if lo.size < 2 or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) or np.any(lo > hi):
        return False
    if lo[0] <= 0 <= hi[0]:
        return False                                 # the degree may drop: roots may come from infinity
    if lo[-1] <= 0 <= hi[-1]:
        return False                                 # a member with a root at 0
    mid = 0.5 * lo + 0.5 * hi                        # within [lo, hi]: a member
    mid = np.minimum(np.maximum(mid, lo), hi)
    if not member_unstable(mid):
        return False
    n = lo.size - 1
    parts = _parts(lo, hi)
    big = _omega_bound(parts, n)
    edges = big * _edges(start)
    w1, w2 = edges[:-1], edges[1:]
    for _ in range(rounds + 1):
        ok = _excluded(parts, w1, w2)
        w1, w2 = w1[~ok], w2[~ok]
        if w1.size == 0:
            return True
        if _holds_zero(parts, w1):
            return False                             # 0 is in the value set at some w: no claim can follow
        if 2 * w1.size > max_intervals:
            return False
        mid_w = np.where(w1 > 0, np.sqrt(w1 * np.maximum(w2, w1)), 0.5 * w2)
        w1, w2 = np.r_[w1, mid_w], np.r_[mid_w, w2]
    return False
