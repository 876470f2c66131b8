"""Graded infeasibility over the stabilizing gains, for the loop-shaping search (:mod:`qft.shaping`).

A shape ``k * shape(s)`` with no admissible gain that stabilizes every plant is graded by the
least, over the gains ``k`` that stabilize the search's plants, of how deep ``k`` sits inside
the forbidden gain interval that forbids it most (dB of the gain).  Unlike a grade over every
gain, this one does not reward a shape whose only near-admissible gains destabilize the loop
(on problems such as ``specs/pitch_5param.yaml`` nearly every shape has admissible gains only
on the unstable side): it is continuous in the shape wherever the stabilizing set's ends move
continuously, and 0 exactly when an admissible gain stabilizes the plants used.

Both functions are guides for the search, never verdicts: a design is always re-solved and
checked on the whole family.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["stabilizing_set", "depth_over_db"]


def stabilizing_set(Np, Dp, num, den, n_rows=64):
    """The gains ``k > 0`` for which ``Dp den + k Np num`` is Hurwitz for the plants used.

    Parameters
    ----------
    Np, Dp : np.ndarray
        Plant numerators and denominators ``(n_plants, width)`` (highest power first, common width).
    num, den : np.ndarray
        The (realized, unit-gain) controller shape's coefficients.
    n_rows : int
        At most this many plants are used (the first, the nominal, and an even spread of the
        rest): the set is exact for those plants (:func:`qft.guidance._stabilizing_gains_rows`)
        and a superset of the family's.

    Returns
    -------
    list of (float, float)
        Ascending open intervals (``hi`` may be ``inf``); empty when no gain stabilizes them.
    """
    from .batchrational import polymul_rows
    from .guidance import _stabilizing_gains_rows

    n = Np.shape[0]
    if n == 0:
        return [(0.0, math.inf)]
    rows = np.arange(n) if n <= n_rows else np.unique(np.r_[0, np.linspace(0, n - 1, n_rows - 1).astype(int)])
    num = np.atleast_1d(np.asarray(num, dtype=float))[None, :]
    den = np.atleast_1d(np.asarray(den, dtype=float))[None, :]
    N = polymul_rows(np.repeat(num, rows.size, axis=0), Np[rows])
    D = polymul_rows(np.repeat(den, rows.size, axis=0), Dp[rows])
    width = max(N.shape[1], D.shape[1])
    N = np.c_[np.zeros((rows.size, width - N.shape[1])), N]
    D = np.c_[np.zeros((rows.size, width - D.shape[1])), D]
    lead = int(np.argmax((np.abs(N) + np.abs(D)).max(axis=0) > 0))
    return _stabilizing_gains_rows(N[:, lead:], D[:, lead:])


def depth_over_db(lo, hi, allowed, n_grid=128):
    """``min over k in allowed`` of ``max_i`` the depth of ``k`` inside ``(lo_i, hi_i)``, in dB of the gain.

    The depth of ``k`` in ``(lo, hi)`` is ``min(log(k/lo), log(hi/k))`` (0 outside; an end at 0 or
    inf is infinitely far, so such an interval forbids by ``log(hi/k)`` or ``log(k/lo)`` alone).
    The envelope ``max_i depth_i`` is piecewise linear in ``log k``; it is minimized over each
    allowed interval (clipped to the intervals' span plus a decade: beyond, only the half-infinite
    intervals matter and they grow) on a grid, refined by golden-section search around the best
    point.  Returns ``(depth_db, k)``: ``(0, k)`` when some allowed gain is outside every
    interval, ``(inf, nan)`` when ``allowed`` is empty or every allowed gain is infinitely deep.

    Parameters
    ----------
    lo, hi : np.ndarray
        Forbidden open gain intervals.
    allowed : list of (float, float)
        The gains to minimize over (e.g. :func:`stabilizing_set`).
    n_grid : int
        Grid points per allowed interval.

    Example
    -------
    Forbidden ``(1, 10)``; allowed ``(2, 3)``: the least depth is at ``k = 2``, ``20 log10(2/1)`` dB:

    >>> d, k = depth_over_db(np.array([1.0]), np.array([10.0]), [(2.0, 3.0)])
    >>> round(d, 4), round(k, 4)
    (6.0206, 2.0)
    """
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    keep = hi > lo
    lo, hi = lo[keep], hi[keep]
    if not allowed:
        return math.inf, math.nan
    if lo.size == 0:
        a0, b0 = allowed[0]
        return 0.0, (a0 * 2 if math.isinf(b0) else (math.sqrt(a0 * b0) if a0 > 0 else b0 / 2))
    with np.errstate(divide="ignore"):
        llo, lhi = np.log(lo), np.log(hi)
    ends = np.r_[llo[np.isfinite(llo)], lhi[np.isfinite(lhi)]]
    span_a, span_b = (float(ends.min()) - math.log(10), float(ends.max()) + math.log(10)) if ends.size else (-1.0, 1.0)

    def env(x):
        x = np.atleast_1d(np.asarray(x, dtype=float))[:, None]
        with np.errstate(invalid="ignore"):
            d = np.minimum(x - llo[None, :], lhi[None, :] - x)
        return np.maximum(d, 0.0).max(axis=1)

    best, best_x = math.inf, math.nan
    for a, b in allowed:
        la = math.log(a) if a > 0 else -math.inf
        lb = math.log(b) if math.isfinite(b) else math.inf
        # a hair inside the open interval's ends
        ea, eb = max(la, span_a), min(lb, span_b)
        if not eb >= ea:
            # the allowed piece lies wholly beyond the span: its nearer end
            x0 = ea if la > span_b else eb
            if not math.isfinite(x0):
                continue
            v = float(env(x0)[0])
            if v < best:
                best, best_x = v, x0
            continue
        pad = 1e-9 * max(1.0, abs(ea), abs(eb))
        xs = np.linspace(ea + (pad if ea == la else 0.0), eb - (pad if eb == lb else 0.0), n_grid) \
            if eb > ea else np.array([ea])
        v = env(xs)
        i = int(np.argmin(v))
        if v[i] < best:
            best, best_x = float(v[i]), float(xs[i])
        if v[i] > 0 and xs.size > 2:
            best, best_x = _golden(env, xs[max(i - 1, 0)], xs[min(i + 1, xs.size - 1)], best, best_x, 24)
    if not math.isfinite(best_x):
        return math.inf, math.nan
    return 20 / math.log(10) * best, math.exp(best_x)


def _golden(f, u, w, best, best_x, iterations):
    """Golden-section search of ``f`` (two points at a time) on ``[u, w]``: the least ``(value, x)`` seen,
    starting from ``(best, best_x)``."""
    g = (math.sqrt(5) - 1) / 2
    for _ in range(iterations):
        c, e = w - g * (w - u), u + g * (w - u)
        vc, ve = f(np.array([c, e]))
        if min(vc, ve) < best:
            best, best_x = (float(vc), c) if vc < ve else (float(ve), e)
        if vc < ve:
            w = e
        else:
            u = c
    return best, best_x


def least_stabilizing(pieces, allowed, margin_db):
    """Candidate gains of ``pieces`` (admissible intervals) inside ``allowed`` (stabilizing intervals), ascending.

    Each non-empty intersection gives one candidate: its lower end, moved ``max(margin_db, 0.01)`` dB
    inside when that end is a stability boundary (the admissible pieces are already shrunk by the
    margin), or its geometric middle when the intersection is narrower than that.  The caller tests
    each on the whole family (the stabilizing set may come from a sample of the plants).

    Example
    -------
    >>> [round(k, 6) for k in least_stabilizing([(1.0, 5.0), (8.0, math.inf)], [(2.0, 9.0)], 0.0)]
    [2.002304, 8.0]
    """
    f = 10 ** (max(margin_db, 0.01) / 20)
    out = []
    for a, b in pieces:
        for c, d in allowed:
            lo, hi = max(a, c), min(b, d)
            if not hi > lo or lo <= 0:
                continue
            k = lo * f if c > a else lo
            if not k < hi:
                k = math.sqrt(lo * hi) if math.isfinite(hi) else 2 * lo
            out.append(k)
    return sorted(out)


def envelope_db(lo, hi, ks):
    """``max_i`` the depth (dB of the gain) of each gain of ``ks`` inside the forbidden intervals ``(lo_i, hi_i)``.

    The envelope whose least value :func:`depth_over_db` finds; 0 where a gain is outside every interval.

    Example
    -------
    >>> [round(float(v), 4) for v in envelope_db(np.array([1.0]), np.array([100.0]), np.array([0.5, 10.0, 50.0]))]
    [0.0, 20.0, 6.0206]
    """
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    keep = hi > lo
    lo, hi = lo[keep], hi[keep]
    x = np.log(np.atleast_1d(np.asarray(ks, dtype=float)))[:, None]
    if lo.size == 0:
        return np.zeros(x.shape[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.minimum(x - np.log(lo)[None, :], np.log(hi)[None, :] - x)
    return 20 / math.log(10) * np.maximum(d, 0.0).max(axis=1)


def nearest_window_below(lo, hi, allowed, k1, n_grid=400):
    """The least-forbidden gain below ``k1`` that is not on the slope down to ``k1``: ``(depth_db, k)``.

    ``k1`` is the least admissible gain, so every allowed gain below it is forbidden and the envelope
    (:func:`envelope_db`) falls to 0 at ``k1``.  A closed admissible window shows as a valley of the
    envelope below ``k1``: the least envelope value below the first local maximum met going down from
    ``k1`` (a grid of ``n_grid`` points per allowed interval, refined by golden-section search around
    the best grid point).  ``(inf, nan)`` when there is no such valley.

    Example
    -------
    Forbidden ``(0, 1.5)``, ``(1, 4.2)`` and ``(4, 10)``, ``k1 = 10``: two closed windows, at
    ``k = sqrt(1.5)`` (``20 log10(1.5)/2 = 1.76`` dB deep) and at ``k = sqrt(4 * 4.2)``
    (``20 log10(4.2/4)/2 = 0.2119`` dB deep); the slope from ``k1`` down to the peak at ``sqrt(40)``
    does not count:

    >>> lo, hi = np.array([0.0, 1.0, 4.0]), np.array([1.5, 4.2, 10.0])
    >>> d, k = nearest_window_below(lo, hi, [(0.0, math.inf)], 10.0)
    >>> round(d, 4), round(k, 4)
    (0.2119, 4.0988)
    """
    best, best_k = math.inf, math.nan
    top = math.log(k1)
    for a, b in allowed:
        la = math.log(a) if a > 0 else top - 10 * math.log(10)
        lb = min(math.log(b) if math.isfinite(b) else top, top)
        if not lb > la:
            continue
        xs = np.linspace(la, lb, n_grid)
        env = envelope_db(lo, hi, np.exp(xs))
        # from the top down: past the slope that falls to k1 (the envelope rises going down), to its first peak
        j = xs.size - 1
        if lb >= top - 1e-12:
            while j > 0 and env[j - 1] >= env[j]:
                j -= 1
        if j <= 1:
            continue
        # every grid valley that may hide the least value (the envelope has slope 20/ln(10) dB per unit of
        # log k, so a valley's bottom is at most half a step times that below its best grid point)
        e = env[:j]
        step_db = 20 / math.log(10) * float(xs[1] - xs[0])
        interior = np.r_[True, e[1:-1] <= e[:-2], True] & np.r_[True, e[1:-1] <= e[2:], True] if e.size > 2 \
            else np.ones(e.size, dtype=bool)
        cand = np.flatnonzero(interior & (e <= e.min() + step_db))
        cand = cand[np.argsort(e[cand])][:12]
        v, x_best = math.inf, math.nan
        for i in cand:
            vi, xi = _golden(lambda x: envelope_db(lo, hi, np.exp(x)), xs[max(i - 1, 0)], xs[min(i + 1, j - 1)],
                             float(e[i]), float(xs[i]), 40)
            if vi < v:
                v, x_best = vi, xi
        if v < best:
            best, best_k = v, math.exp(x_best)
    return best, best_k
