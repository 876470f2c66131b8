"""Closed-loop root counts of many polynomials at once, proved by the Routh array in interval arithmetic.

For a real polynomial ``a0 s^n + ... + an`` with ``a0 > 0`` whose Routh array
has no zero in its first column, the number of sign changes of that column
is the number of roots in ``Re s > 0`` and no root lies on the imaginary axis
(Routh's theorem).  :func:`routh_counts` builds the array for a whole batch
(one polynomial per row) in midpoint-radius interval arithmetic with a
rigorous bound on every rounding error (``|fl(x op y) - x op y| <= u |fl(x op
y)|``, ``u = 2^-53``, radii rounded upwards by a relative 1e-12 more), taking
the float coefficients as exact.  A row whose first-column interval excludes
zero everywhere gets its exact count; any other row (a zero, an axis root,
too much cancellation) gets ``-1`` and the caller decides it with the exact
rational count (:func:`qft.certify.nyquist.rhp_root_count`).  So a count
returned here is a proof, never an estimate.
"""

from __future__ import annotations

import numpy as np

__all__ = ["routh_counts", "companion_roots_real_max", "family_stability"]

_U = 2.0 ** -53
_GROW = 1.0 + 1e-12
_TINY = 2.0 ** -1022 * 4          # underflow: an absolute error below the smallest normal


def _mul(a, ra, b, rb):
    c = a * b
    r = (np.abs(a) * rb + ra * np.abs(b) + ra * rb + _U * np.abs(c)) * _GROW + _TINY
    return c, r


def _sub(a, ra, b, rb):
    c = a - b
    return c, (ra + rb + _U * np.abs(c)) * _GROW + _TINY


def _div(a, ra, b, rb):
    c = a / b
    den = np.abs(b) - rb
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(den > 0, (ra + np.abs(c) * rb) / den * (1 + 4 * _U) + _U * np.abs(c), np.inf) * _GROW + _TINY
    return c, r


def routh_counts(coef: np.ndarray) -> np.ndarray:
    """Roots in ``Re s > 0`` of each row's polynomial, proved; ``-1`` where the interval test cannot decide.

    Parameters
    ----------
    coef : np.ndarray, shape (n, d + 1)
        Real coefficients, highest power first, ``coef[:, 0] != 0`` (rows
        with a zero leading coefficient get ``-1``).

    Returns
    -------
    np.ndarray of int, shape (n,)
        The exact number of roots with positive real part, or ``-1``.

    Example
    -------
    ``(s + 1)(s + 2)(s - 4)`` has one root in the right half-plane,
    ``s^3 + s^2 + s + 1`` has two on the imaginary axis (undecided here):

    >>> routh_counts(np.array([[1.0, -1.0, -10.0, -8.0], [1.0, 1.0, 1.0, 1.0]])).tolist()
    [1, -1]
    """
    c = np.asarray(coef, dtype=float)
    n, width = c.shape
    deg = width - 1
    sign = np.where(c[:, :1] < 0, -1.0, 1.0)
    c = c * sign
    ok = c[:, 0] > 0
    if deg == 0:
        return np.where(ok, 0, -1)
    cols = deg // 2 + 1
    prev = np.zeros((n, cols))
    cur = np.zeros((n, cols))
    prev[:, :len(range(0, width, 2))] = c[:, 0::2]
    cur[:, :len(range(1, width, 2))] = c[:, 1::2]
    rp, rc = np.zeros_like(prev), np.zeros_like(cur)
    first = [(prev[:, 0], rp[:, 0]), (cur[:, 0], rc[:, 0])]
    with np.errstate(all="ignore"):
        for _ in range(deg - 1):
            a0, ra0 = cur[:, :1], rc[:, :1]
            b0, rb0 = prev[:, :1], rp[:, :1]
            # new[j] = (a0 * prev[j + 1] - b0 * cur[j + 1]) / a0
            p1, rp1 = np.c_[prev[:, 1:], np.zeros((n, 1))], np.c_[rp[:, 1:], np.zeros((n, 1))]
            c1, rc1 = np.c_[cur[:, 1:], np.zeros((n, 1))], np.c_[rc[:, 1:], np.zeros((n, 1))]
            x, rx = _mul(a0, ra0, p1, rp1)
            y, ry = _mul(b0, rb0, c1, rc1)
            d, rd = _sub(x, rx, y, ry)
            new, rnew = _div(d, rd, a0, ra0)
            prev, rp, cur, rc = cur, rc, new, rnew
            first.append((cur[:, 0], rc[:, 0]))
    mids = np.stack([f[0] for f in first], axis=1)
    rads = np.stack([f[1] for f in first], axis=1)
    decided = ok & np.all(np.isfinite(mids) & np.isfinite(rads) & (np.abs(mids) > rads), axis=1)
    changes = np.sum(np.signbit(mids[:, 1:]) != np.signbit(mids[:, :-1]), axis=1)
    return np.where(decided, changes, -1)


def companion_roots_real_max(coef: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(max real part, max |root|)`` of each row's roots by batched companion-matrix eigenvalues.

    The same computation as :func:`numpy.roots` (the eigenvalues of the
    companion matrix), for many polynomials of one degree at once; rows must
    have a non-zero leading coefficient.

    Example
    -------
    >>> re, mag = companion_roots_real_max(np.array([[1.0, 3.0, 2.0]]))
    >>> [round(float(x), 12) for x in (re[0], mag[0])]
    [-1.0, 2.0]
    """
    c = np.asarray(coef, dtype=float)
    n, width = c.shape
    deg = width - 1
    if deg == 0:
        return np.full(n, -np.inf), np.zeros(n)
    A = np.zeros((n, deg, deg))
    A[:, 0, :] = -c[:, 1:] / c[:, :1]
    if deg > 1:
        A[:, np.arange(1, deg), np.arange(deg - 1)] = 1.0
    ev = np.linalg.eigvals(A)
    return ev.real.max(axis=1), np.abs(ev).max(axis=1)


#: Plant sets from this size on use :func:`family_stability` (below it the
#: per-plant path of :func:`qft.loop.continuous_stability` is as fast: at 37
#: pitch plants the batch takes 14 ms against 62 ms, first calls).
BATCH_STABILITY_MIN = 8


class _Subset:
    """A few plants of a set, with the interface :func:`qft.certify.nyquist.family_delay_stability` reads."""

    def __init__(self, plant, index):
        self._plant, self._index = plant, index
        self.n_plants = len(index)

    def rational(self, i):
        return self._plant.rational(int(self._index[i]))

    def parameters_of(self, i):
        return self._plant.parameters_of(int(self._index[i]))


class _SubsetProblem:
    def __init__(self, plant, index):
        self.plant = _Subset(plant, index)


def family_stability(plant, controller_rational, rel_tol):
    """Closed-loop stability of every plant of a rational (dead-time-free, proper) family, batched.

    The same verdict and records as the per-plant path of
    :func:`qft.loop.continuous_stability`: the rightmost roots by companion
    eigenvalues (what ``np.roots`` computes), cross-checked by an exact
    count -- the Routh array in rigorous interval arithmetic
    (:func:`routh_counts`) where it decides, else the exact rational count
    of :func:`qft.certify.nyquist.family_delay_stability` for that plant.
    Where the two disagree the exact count decides.  Returns None when the
    family is not a batch of one degree (dead times, improper loops, no
    batched rational form): the caller's per-plant path applies.
    """
    from dataclasses import replace

    from .batchrational import polymul_rows
    from .certify.nyquist import family_delay_stability
    from .report import PlantStability, Stability, UnstablePlant

    br = plant.batch_rational()
    C = controller_rational
    if br is None or C.delay > 0 or np.any(br.delay > 0):
        return None
    num = polymul_rows(np.asarray(C.num, dtype=float)[None, :], br.num)
    den = polymul_rows(np.asarray(C.den, dtype=float)[None, :], br.den)
    if num.shape[1] > den.shape[1]:
        return None
    cl = den.copy()
    cl[:, den.shape[1] - num.shape[1]:] += num
    if not np.all((den[:, 0] != 0) & (cl[:, 0] != 0) & br.regular):
        return None                             # some plant of a lower degree: the per-plant path
    n = plant.n_plants
    re, mag = companion_roots_real_max(cl)
    tol = rel_tol * np.maximum(1.0, mag)
    roots_unstable = ~(re < -tol)
    z = routh_counts(cl)
    undecided = np.flatnonzero(z < 0)
    exact_records = {}
    if undecided.size:
        sub = family_delay_stability(_SubsetProblem(plant, undecided), C)
        for j, u in enumerate(undecided.tolist()):
            exact_records[u] = sub.plants[j]
    records, unstable, exact_unstable = [], [], []
    for i in range(n):
        params = plant.parameters_of(i)
        if i in exact_records:
            rec = exact_records[i]
            rec = replace(rec, how=rec.how + ", roots cross-check",
                          detail=f"{rec.detail}; rightmost root (np.roots) {re[i]:.6g}", max_pole_real=float(re[i]))
            stable = rec.stable
        else:
            stable = bool(z[i] == 0)
            rec = PlantStability(params, stable,
                                 "exact root count (Routh array, interval arithmetic), roots cross-check",
                                 f"Z = {int(z[i])} closed-loop roots in Re s > 0; rightmost root (companion "
                                 f"eigenvalues) {re[i]:.6g}", float(re[i]))
        records.append(rec)
        if roots_unstable[i]:
            unstable.append(UnstablePlant(params, float(re[i])))
        if not stable:
            exact_unstable.append(UnstablePlant(params, float(re[i])))
    worst = float(np.max(re)) if n else -np.inf
    method = "roots of num(CP) + den(CP), cross-checked by an exact Routh-Hurwitz count"
    same = bool(np.array_equal(roots_unstable, np.array([not r.stable for r in records])))
    if not same:
        return Stability(not exact_unstable, records[0].stable, tuple(exact_unstable), n, worst,
                         method + " (the float roots disagreed: the exact count decides)", plants=tuple(records))
    return Stability(not unstable, not roots_unstable[0], tuple(unstable), n, worst, method, plants=tuple(records))
