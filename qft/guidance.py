"""Guidance: which way to move the loop, and by how much.

A margin says how far the nominal loop ``L0`` sits from the nearest forbidden
edge; it does not say which way to go.  This module turns the exact bounds at
the loop's own phase into directions:

- :func:`allowed_db` -- the allowed magnitude intervals of ``|L0|`` (dB) at one
  phase, the complement of the forbidden ones;
- :func:`needed_db` -- the signed change of ``|L0|`` (dB) that reaches the
  nearest allowed magnitude (0 when ``|L0|`` is already allowed);
- :func:`guidance_at` -- both for one spec and one frequency, from the template;
- :func:`stabilizing_gains` -- the exact set of gain factors ``k`` for which
  ``k C`` stabilizes every plant (root-locus crossing gains of the family);
- :func:`admissible_gain` -- the gain factors on the current controller that
  meet every design-frequency bound *and* keep every plant stable.

Everything here is plain numpy (no matplotlib, no python-control): the browser
app (``qft shape``) imports these functions to annotate its chart.  Units: gain
factors are plain ratios, magnitudes in dB only in the ``*_db`` names, phases
in radians.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .bounds import forbidden_at_own_phase, forbidden_intervals, hull_vertices, union
from .report import direction_text

__all__ = ["Guidance", "GainSet", "allowed_db", "needed_db", "guidance_at", "stabilizing_gains",
           "admissible_gain", "design_frequency_gains", "design_frequency_guidance", "dense_hint",
           "guidance_from_intervals", "other_direction_db", "intersect_intervals", "direction_text"]

Interval = tuple[float, float]


def _db(x: float) -> float:
    if x <= 0:
        return -math.inf
    if math.isinf(x):
        return math.inf
    return 20.0 * math.log10(x)


def allowed_db(lo: Sequence[float] | np.ndarray, hi: Sequence[float] | np.ndarray) -> tuple[Interval, ...]:
    """Allowed intervals of ``20 log10 |L0|`` (dB) given the forbidden ones at one phase.

    Parameters
    ----------
    lo, hi : sequence of float
        Disjoint forbidden open intervals ``lo < |L0| < hi`` as magnitude
        *ratios* (``0`` / ``inf`` for open ends), sorted by ``lo``
        (as returned by :func:`qft.bounds.forbidden_intervals`).

    Returns
    -------
    tuple of (float, float)
        The complement in ``(0, inf)`` as closed intervals in dB, ascending
        (``-inf`` / ``inf`` for open ends).  Empty when nothing is allowed.

    Example
    -------
    ``|L/(1+L)| <= 1.2`` of one plant at -180 deg forbids -5.26 to 15.56 dB:

    >>> [(round(a, 2), round(b, 2)) for a, b in allowed_db([6 / 11], [6.0])]
    [(-inf, -5.26), (15.56, inf)]
    """
    out: list[Interval] = []
    start = 0.0
    for a, b in sorted(zip((float(x) for x in lo), (float(x) for x in hi))):
        if a > start:
            out.append((_db(start), _db(a)))
        start = max(start, b)
    if start < math.inf:
        out.append((_db(start), math.inf))
    return tuple(out)


def needed_db(mag_db: float, allowed: Sequence[Interval]) -> float | None:
    """The signed change of ``|L0|`` in dB that reaches the nearest allowed magnitude.

    Parameters
    ----------
    mag_db : float
        The loop's magnitude ``20 log10 |L0|`` in dB.
    allowed : sequence of (float, float)
        Allowed intervals in dB (:func:`allowed_db`).

    Returns
    -------
    float or None
        ``0.0`` when ``mag_db`` is allowed; otherwise the change (positive:
        raise ``|L0|``) to the nearest allowed edge; None when nothing is allowed.

    Example
    -------
    >>> needed_db(0.0, [(-math.inf, -5.26), (15.56, math.inf)])
    -5.26
    >>> needed_db(10.0, [(-math.inf, -5.26), (15.56, math.inf)])
    5.56
    """
    best: float | None = None
    for a, b in allowed:
        if a <= mag_db <= b:
            return 0.0
        d = a - mag_db if a > mag_db else b - mag_db
        if best is None or abs(d) < abs(best):
            best = d
    return None if best is None else round(best, 12)


def other_direction_db(mag_db: float, allowed: Sequence[Interval]) -> float | None:
    """The change the other way from :func:`needed_db` (None when there is none or ``|L0|`` is allowed)."""
    near = needed_db(mag_db, allowed)
    if near is None or near == 0.0:
        return None
    cands = [float(a - mag_db) if a > mag_db else float(b - mag_db) for a, b in allowed if not (a <= mag_db <= b)]
    other: list[float] = sorted((d for d in cands if d * near < 0), key=abs)
    return round(other[0], 12) if other else None


@dataclass(frozen=True)
class Guidance:
    """Where ``|L0|`` may go at one frequency and phase, and the change that gets it there.

    ``needed_db`` is 0 when ``|L0|`` is allowed, None when nothing is allowed
    at that phase; ``other_db`` the change in the opposite direction (None if
    there is none); ``allowed_db`` the allowed intervals in dB.
    """

    mag_db: float
    needed_db: float | None
    other_db: float | None
    allowed_db: tuple[Interval, ...]

    def to_dict(self) -> dict:
        return {"needed_db": self.needed_db, "other_db": self.other_db,
                "allowed_db": [list(iv) for iv in self.allowed_db]}


def guidance_from_intervals(mag_db: float, lo: Sequence[float] | np.ndarray,
                            hi: Sequence[float] | np.ndarray) -> Guidance:
    """:class:`Guidance` for a magnitude (dB) and the forbidden ratio intervals at its phase."""
    allowed = allowed_db(lo, hi)
    return Guidance(float(mag_db), needed_db(mag_db, allowed), other_direction_db(mag_db, allowed), allowed)


def guidance_at(spec_type: str, P: Sequence[complex], P0: complex, W: float, L0: complex) -> Guidance:
    """Guidance for one spec at one frequency, exact at the loop's own phase.

    Parameters
    ----------
    spec_type : str
        A spec type of :data:`qft.spectypes.SPEC_TABLE`.
    P : sequence of complex, shape (n_plants,)
        The template at this frequency.
    P0 : complex
        The nominal plant's response at this frequency.
    W : float
        The bound, a magnitude ratio (``|TU|/|TL|`` for tracking).
    L0 : complex
        The nominal loop ``C P0`` at this frequency.

    Returns
    -------
    Guidance

    Example
    -------
    One plant, ``|L/(1+L)| <= 1.2``, ``L0 = -1`` (0 dB at -180 deg): lower
    ``|L0|`` by 5.26 dB, or raise it by 15.56 dB:

    >>> g = guidance_at("stability", [1.0], 1.0, 1.2, -1.0)
    >>> round(g.needed_db, 2), round(g.other_db, 2)
    (-5.26, 15.56)
    """
    _, lo, hi = forbidden_intervals(spec_type, np.asarray(P, dtype=complex), complex(P0), float(W),
                                    [float(np.angle(L0))])
    return guidance_from_intervals(_db(abs(L0)), lo, hi)


def intersect_intervals(a: Sequence[Interval], b: Sequence[Interval]) -> list[Interval]:
    """Intersection of two ascending unions of intervals (closed ends kept as given).

    >>> intersect_intervals([(1.0, 3.0), (5.0, 9.0)], [(2.0, 6.0)])
    [(2.0, 3.0), (5.0, 6.0)]
    """
    out, i, j = [], 0, 0
    a, b = sorted(a), sorted(b)
    while i < len(a) and j < len(b):
        lo, hi = max(a[i][0], b[j][0]), min(a[i][1], b[j][1])
        if lo < hi:
            out.append((lo, hi))
        if a[i][1] < b[j][1]:
            i += 1
        else:
            j += 1
    return out


def _padded(polys: Sequence[np.ndarray]) -> np.ndarray:
    n = max(p.size for p in polys)
    return np.array([np.r_[np.zeros(n - p.size), p] for p in polys], dtype=float)


def _all_stable(polys: np.ndarray, rel_tol: float = 1e-9) -> bool:
    """Every row (coefficients, highest first, common length) Hurwitz, by companion eigenvalues."""
    lead = polys[:, 0]
    if np.any(np.abs(lead) <= 1e-14 * np.abs(polys).max(axis=1)):
        # a degree drop: fall back to np.roots row by row
        for row in polys:
            try:
                with np.errstate(all="ignore"):
                    r = np.roots(np.trim_zeros(row, "f"))
            except np.linalg.LinAlgError:
                return False                     # not finite in floating point: not counted as stabilizing
            if r.size and not np.all(r.real < -rel_tol * max(1.0, float(np.abs(r).max()))):
                return False
        return True
    deg = polys.shape[1] - 1
    if deg == 0:
        return True
    mats = np.zeros((polys.shape[0], deg, deg))
    with np.errstate(all="ignore"):
        mats[:, 0, :] = -polys[:, 1:] / lead[:, None]
    mats[:, 1:, :-1] = np.eye(deg - 1)
    if not np.all(np.isfinite(mats)):
        # coefficient ratios beyond float range (a gain of 1e-200 on a large loop): undecidable in
        # floating point here, so not counted as stabilizing (this is guidance, never the verdict)
        return False
    try:
        ev = np.linalg.eigvals(mats)
    except np.linalg.LinAlgError:
        return False
    return bool(np.all(ev.real < -rel_tol * np.maximum(1.0, np.abs(ev))))


def _crossing_gains(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """Positive gains ``k`` at which ``den + k num`` has a root on the imaginary axis (or drops degree)."""
    n = max(num.size, den.size)
    N = np.r_[np.zeros(n - num.size), num]
    D = np.r_[np.zeros(n - den.size), den]
    # p(jw) = sum c_m (jw)^m: real part from m = 0, 2, 4 ... (sign (-1)^(m/2)), imaginary from odd m
    powers = np.arange(n - 1, -1, -1)
    unit = (1j) ** powers
    def split(c):
        re = np.where(powers % 2 == 0, c * unit.real, 0.0)
        im = np.where(powers % 2 == 1, c * unit.imag, 0.0)
        return re, im          # coefficients of w^m, highest first
    Nr, Ni = split(N)
    Dr, Di = split(D)
    # Im(D(jw) conj N(jw)) = Di Nr - Dr Ni = 0
    q = np.polysub(np.polymul(Di, Nr), np.polymul(Dr, Ni))
    q = np.trim_zeros(q, "f")
    ws = [0.0]
    if q.size > 1 and np.any(q != 0):
        r = np.roots(q)
        ws += [float(x.real) for x in r if abs(x.imag) <= 1e-7 * max(1.0, abs(x)) and x.real > 0]
    ks = []
    for w in ws:
        s = 1j * w
        Nv, Dv = np.polyval(N, s), np.polyval(D, s)
        if abs(Nv) > 0:
            k = complex(-Dv / Nv)
            if k.real > 0 and abs(k.imag) <= 1e-6 * max(1.0, abs(k)):
                ks.append(k.real)
    if N[0] != 0 and D[0] != 0 and -D[0] / N[0] > 0:
        ks.append(float(-D[0] / N[0]))      # the leading coefficient vanishes: a root through infinity
    return np.array(ks)


def stabilizing_gains(plant_rationals: Sequence, controller_rational) -> list[Interval]:
    """The gain factors ``k > 0`` for which ``k C`` stabilizes every plant, exactly.

    Stability of ``den_C den_P + k num_C num_P`` changes only at the gains
    where a root crosses the imaginary axis (``k = -D(jw)/N(jw)`` real,
    ``Im(D(jw) conj N(jw)) = 0``) or the degree drops.  Each plant's own
    crossing gains cut ``(0, inf)`` into pieces on which that plant's
    stability is constant; one companion-matrix eigenvalue test inside each
    piece decides it (every plant and piece in one batched call,
    :func:`_stabilizing_gains_rows`).  The family is stable exactly where no
    plant is unstable: the complement of the closure of the union of the
    unstable pieces.  (:func:`_stabilizing_gains_reference`, one test of the
    whole family between consecutive crossing gains of all plants, is the
    same set; the tests compare them.)

    Parameters
    ----------
    plant_rationals : sequence of qft.expr.Rational
        The plants (no dead time).
    controller_rational : qft.expr.Rational
        The controller ``C`` (no dead time).

    Returns
    -------
    list of (float, float)
        Ascending open intervals of ``k`` (``hi`` may be ``inf``).

    Example
    -------
    ``1/(s (s + 1) (s + 2))`` with ``C = 1`` is stable for ``0 < k < 6``:

    >>> from qft.expr import Expression
    >>> P = Expression.parse("1/(s*(s + 1)*(s + 2))").rational()
    >>> [(round(a, 6), round(b, 6)) for a, b in stabilizing_gains([P], Expression.parse("1").rational())]
    [(0.0, 6.0)]
    """
    C = controller_rational
    nums = [np.polymul(C.num, r.num) for r in plant_rationals]
    dens = [np.polymul(C.den, r.den) for r in plant_rationals]
    if not nums:
        return [(0.0, math.inf)]
    L = max(max(n.size for n in nums), max(d.size for d in dens))
    N = _padded([np.r_[np.zeros(L - n.size), n] for n in nums])
    D = _padded([np.r_[np.zeros(L - d.size), d] for d in dens])
    return _stabilizing_gains_rows(N, D)


def _stabilizing_gains_reference(plant_rationals: Sequence, controller_rational) -> list[Interval]:
    """The previous path of :func:`stabilizing_gains`: one family test between consecutive crossing gains.

    Every plant's crossing gains (:func:`_crossing_gains`, one plant at a time)
    are merged; between consecutive ones the whole family is tested by one
    eigenvalue call.  Quadratic in the plant count (a test of every plant per
    piece); kept as the oracle of the batched path.
    """
    C = controller_rational
    nums = [np.polymul(C.num, r.num) for r in plant_rationals]
    dens = [np.polymul(C.den, r.den) for r in plant_rationals]
    cuts = np.unique(np.concatenate([_crossing_gains(n, d) for n, d in zip(nums, dens)] + [np.zeros(0)]))
    cuts = cuts[np.isfinite(cuts) & (cuts > 0)]
    edges = np.r_[0.0, cuts, math.inf]
    L = max(max(n.size for n in nums), max(d.size for d in dens))
    Np, Dp = _padded([np.r_[np.zeros(L - n.size), n] for n in nums]), _padded([np.r_[np.zeros(L - d.size), d]
                                                                               for d in dens])
    out: list[Interval] = []
    for a, b in zip(edges[:-1], edges[1:]):
        k = _piece_gain(a, b)
        if _all_stable(Dp + k * Np):
            if out and out[-1][1] == a:
                out[-1] = (out[-1][0], float(b))
            else:
                out.append((float(a), float(b)))
    return out


def _piece_gain(a: float, b: float) -> float:
    """The test gain inside the piece ``(a, b)`` of ``(0, inf)``: its geometric middle (or a finite stand-in)."""
    if a == 0:
        return 1.0 if math.isinf(b) else b / 2
    return 2 * a if math.isinf(b) else math.sqrt(a * b)


def _roots_rows(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.roots`` of every row of ``q`` (highest power first), rows of one shape in one eigenvalue call.

    The same companion matrix as :func:`numpy.roots` (leading and trailing zeros stripped; the
    roots at the origin these stand for are left out), so each row's non-zero roots are those
    ``np.roots`` returns.  Returns ``(row, root)`` flat arrays.
    """
    nzr = q != 0
    has = nzr.any(axis=1)
    first = np.where(has, np.argmax(nzr, axis=1), 0)
    last = np.where(has, q.shape[1] - 1 - np.argmax(nzr[:, ::-1], axis=1), 0)
    keys = first * (q.shape[1] + 1) + last
    owners, roots = [np.zeros(0, dtype=np.intp)], [np.zeros(0, dtype=complex)]
    for key in np.unique(keys[has]):
        rows = np.flatnonzero(has & (keys == key))
        f, la = int(first[rows[0]]), int(last[rows[0]])
        p = q[rows, f:la + 1]
        deg = p.shape[1] - 1
        if deg < 1:
            continue
        A = np.zeros((rows.size, deg, deg))
        A[:, 0, :] = -p[:, 1:] / p[:, :1]
        if deg > 1:
            A[:, 1:, :-1] = np.eye(deg - 1)
        ev = np.linalg.eigvals(A)
        owners.append(np.repeat(rows, deg))
        roots.append(ev.ravel())
    return np.concatenate(owners), np.concatenate(roots)


def _crossing_gains_rows(N: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_crossing_gains` of every row pair of ``N``, ``D`` (common width, highest power first) at once.

    Returns ``(row, gain)`` flat arrays (unsorted, possibly repeated).
    """
    n_rows, width = N.shape
    powers = np.arange(width - 1, -1, -1)
    unit = (1j) ** powers
    even, odd = powers % 2 == 0, powers % 2 == 1
    Nr, Ni = np.where(even, N * unit.real, 0.0), np.where(odd, N * unit.imag, 0.0)
    Dr, Di = np.where(even, D * unit.real, 0.0), np.where(odd, D * unit.imag, 0.0)
    from .batchrational import polymul_rows

    q = polymul_rows(Di, Nr) - polymul_rows(Dr, Ni)
    row, r = _roots_rows(q)
    keep = (np.abs(r.imag) <= 1e-7 * np.maximum(1.0, np.abs(r))) & (r.real > 0)
    own = np.r_[np.arange(n_rows), row[keep]]
    w = np.r_[np.zeros(n_rows), r.real[keep]]
    s = 1j * w
    Nv = np.zeros(w.size, dtype=complex)
    Dv = np.zeros(w.size, dtype=complex)
    for j in range(width):                               # Horner, as np.polyval does
        Nv = Nv * s + N[own, j]
        Dv = Dv * s + D[own, j]
    ok = np.abs(Nv) > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(ok, -Dv / np.where(ok, Nv, 1.0), np.nan)
    ok &= (k.real > 0) & (np.abs(k.imag) <= 1e-6 * np.maximum(1.0, np.abs(k)))
    # the leading coefficient of each row's own degree vanishes at k = -D0/N0: a root through infinity
    nz = (N != 0) | (D != 0)
    lead = np.argmax(nz, axis=1)
    N0, D0 = N[np.arange(n_rows), lead], D[np.arange(n_rows), lead]
    with np.errstate(divide="ignore", invalid="ignore"):
        k0 = np.where((N0 != 0) & (D0 != 0), -D0 / np.where(N0 != 0, N0, 1.0), 0.0)
    drop = np.flatnonzero(k0 > 0)
    return np.r_[own[ok], drop], np.r_[k.real[ok], k0[drop]]


def _stable_rows(P: np.ndarray, rel_tol: float = 1e-9) -> np.ndarray:
    """Hurwitz test of every row of ``P`` (highest power first): one batched eigenvalue call per degree.

    The criterion of :func:`_all_stable`: every companion eigenvalue has
    ``Re < -rel_tol max(1, |ev|)``; for a row whose leading coefficient is
    tiny against its others (``<= 1e-14``), the roots of the row without its
    leading zeros (``np.roots``'s companion matrix) with ``_all_stable``'s
    fallback criterion ``Re < -rel_tol max(1, max |root|)``.  A row ending in
    0 has a root at the origin (not stable); a row not finite in floating
    point counts as not stable (guidance, never a verdict).
    """
    out = np.zeros(P.shape[0], dtype=bool)
    nz = P != 0
    has = nz.any(axis=1) & (P[:, -1] != 0)
    first = np.where(has, np.argmax(nz, axis=1), P.shape[1])
    for f in np.unique(first[has]):
        rows = np.flatnonzero(first == f)
        p = P[rows, f:]
        lead = p[:, 0]
        deg = p.shape[1] - 1
        if deg == 0:
            out[rows] = True
            continue
        with np.errstate(all="ignore"):
            tiny = np.abs(lead) <= 1e-14 * np.abs(p).max(axis=1)
        mats = np.zeros((rows.size, deg, deg))
        with np.errstate(all="ignore"):
            mats[:, 0, :] = -p[:, 1:] / lead[:, None]
        if deg > 1:
            mats[:, 1:, :-1] = np.eye(deg - 1)
        finite = np.all(np.isfinite(mats), axis=(1, 2))
        if not finite.any():
            continue
        try:
            ev = np.linalg.eigvals(mats[finite])
        except np.linalg.LinAlgError:
            out[rows[finite]] = [_all_stable(P[r:r + 1, :], rel_tol) for r in rows[finite]]
            continue
        mod = np.abs(ev)
        each = np.all(ev.real < -rel_tol * np.maximum(1.0, mod), axis=1)
        whole = np.all(ev.real < -rel_tol * np.maximum(1.0, mod.max(axis=1))[:, None], axis=1)
        out[rows[finite]] = np.where(tiny[finite], whole, each)
    return out


def _stabilizing_gains_rows(N: np.ndarray, D: np.ndarray, within: Interval | None = None) -> list[Interval]:
    """The gains ``k > 0`` for which every row ``D + k N`` is Hurwitz (rows: the family's loops).

    ``within=(lo, hi)``: only the pieces whose closure meets ``[lo, hi]`` are tested (the others count as
    stable), so the set returned is exact on ``[lo, hi]`` and may be larger outside it: its
    intersection with any set inside ``[lo, hi]`` is the full computation's (:func:`admissible_gain`
    intersects it with the design-frequency set, inside that set's hull).

    Proof sketch.  For one plant, the roots of ``D + k N`` depend
    continuously on ``k`` while the degree stays; a root can move between
    half-planes only through the imaginary axis, i.e. at a crossing gain of
    that plant (:func:`_crossing_gains`), or through infinity at a degree
    drop.  So between consecutive crossing gains of one plant its stability
    is constant, and one test inside each piece decides the whole piece.
    The family is stable at ``k`` iff no plant is unstable there; the pieces
    are open, so the family's set is ``(0, inf)`` minus the closure of the
    union of every plant's unstable pieces (a crossing gain itself has a root
    on the axis, or is a touching point merged as in the reference path).
    """
    n_rows = N.shape[0]
    row, gain = _crossing_gains_rows(N, D)
    good = np.isfinite(gain) & (gain > 0)
    row, gain = row[good], gain[good]
    # each row's distinct cuts, ascending, padded with inf: (rows, most)
    order = np.lexsort((gain, row))
    row, gain = row[order], gain[order]
    fresh = np.r_[True, (row[1:] != row[:-1]) | (gain[1:] != gain[:-1])] if row.size else np.zeros(0, bool)
    row, gain = row[fresh], gain[fresh]
    count = np.bincount(row, minlength=n_rows)
    most = int(count.max()) if row.size else 0
    cuts = np.full((n_rows, most), np.inf)
    if row.size:
        start_of = np.r_[0, np.cumsum(count)[:-1]]
        cuts[row, np.arange(row.size) - start_of[row]] = gain
    edges = np.c_[np.zeros(n_rows), cuts, np.full(n_rows, np.inf)]
    lo_e, hi_e = edges[:, :-1], edges[:, 1:]
    real = np.isfinite(lo_e)                            # padding pieces (inf, inf) are not pieces
    if within is not None:
        # a piece apart from [lo, hi] (closures disjoint) changes nothing there: an unstable piece's
        # closure that misses [lo, hi] removes no point of it
        real &= (lo_e <= within[1]) & (hi_e >= within[0])
    own = np.nonzero(real)[0]
    a, b = lo_e[real], hi_e[real]
    with np.errstate(invalid="ignore"):
        k = np.where(a == 0, np.where(np.isinf(b), 1.0, b / 2), np.where(np.isinf(b), 2 * a, np.sqrt(a * b)))
    stable = np.zeros(own.size, dtype=bool)
    block = 200_000
    for s in range(0, own.size, block):
        sl = slice(s, s + block)
        stable[sl] = _stable_rows(D[own[sl]] + k[sl, None] * N[own[sl]])
    ua, ub = a[~stable], b[~stable]
    order = np.argsort(ua, kind="stable")
    out: list[Interval] = []
    start = 0.0                      # the right end of the closed unstable union so far
    for x, y in zip(ua[order], ub[order]):
        if x > start:
            out.append((float(start), float(x)))
        start = max(start, float(y))
    if start < math.inf:
        out.append((float(start), math.inf))
    return [(lo_, hi_) for lo_, hi_ in out if lo_ < hi_]


def design_frequency_gains(problem, loop) -> list[Interval]:
    """Gain factors ``k`` on ``loop``'s controller meeting every spec at every design frequency.

    The forbidden ``|L0|`` of each spec at the loop's own phase (exact),
    divided by ``|L0|``; the complement of their union in ``(0, inf)``.

    Returns
    -------
    list of (float, float)
        Ascending closed intervals of ``k`` (plain factors; ``hi`` may be ``inf``).
    """
    omega = problem.frequencies
    P = problem.plant.freqresp(omega)
    L0 = loop.controller_response(omega) * P[0]
    los, his = [np.zeros(0)], [np.zeros(0)]
    for spec in problem.specs:
        m = spec.applies(omega)
        if not m.any():
            continue
        Pm, L0m = P[:, m], L0[m]
        hulls = [hull_vertices(1.0 / (Pm[:, j] / Pm[0, j])) for j in range(Pm.shape[1])] \
            if spec.type == "tracking" else None
        seg, lo, hi = forbidden_at_own_phase(spec.type, Pm, Pm[0], spec.limit(omega[m]), np.angle(L0m), hulls)
        mag = np.abs(L0m)[seg]
        los.append(lo / mag)
        his.append(hi / mag)
    lo, hi = np.concatenate(los), np.concatenate(his)
    _, lo, hi = union((np.zeros(lo.size, dtype=np.intp), lo, hi))
    out: list[Interval] = []
    start = 0.0
    for a, b in zip(lo, hi):
        if a > start:
            out.append((start, float(a)))
        start = max(start, float(b))
    if start < math.inf:
        out.append((start, math.inf))
    return out


@dataclass(frozen=True)
class GainSet:
    """The admissible gain factors on the current controller (:func:`admissible_gain`).

    ``intervals`` is a union of ``[lo, hi]`` pairs of plain factors (``k = 1``
    is the current controller; ``hi`` may be ``inf``), or None with
    ``reason`` saying why it was not computed.  ``contains_current`` says
    whether ``k = 1`` is admissible.
    """

    intervals: tuple[Interval, ...] | None
    reason: str | None = None

    @property
    def contains_current(self) -> bool | None:
        if self.intervals is None:
            return None
        return any(a <= 1.0 <= b for a, b in self.intervals)

    def nearest(self) -> float | None:
        """The admissible factor closest to 1 in dB (1.0 itself when admissible), None when there is none."""
        if not self.intervals:
            return None
        best = None
        for a, b in self.intervals:
            k = min(max(1.0, a), b)
            if best is None or abs(math.log(k)) < abs(math.log(best)):
                best = k
        return best

    def to_dict(self) -> dict | None:
        return {"intervals": None if self.intervals is None else [list(iv) for iv in self.intervals],
                "reason": self.reason}

    def text(self) -> str:
        if self.intervals is None:
            return f"admissible gain: not computed ({self.reason})"
        if not self.intervals:
            return ("admissible gain: none: no gain factor on this controller meets every design-frequency bound "
                    "and keeps every plant stable (change its shape)")
        parts = ", ".join(f"[{_g(a)}, {_g(b)}]" for a, b in self.intervals)
        near = self.nearest()
        tail = "the current gain is inside" if self.contains_current else \
            f"nearest admissible factor {_g(near)} ({_db(near):+.2f} dB)" if near is not None else ""
        return f"admissible gain factors on this controller: {parts} ({tail})"


def _g(x: float) -> str:
    return "inf" if math.isinf(x) else f"{x:.4g}"


def admissible_gain(problem, loop) -> GainSet:
    """Gain factors ``k`` for which ``k C`` meets every design-frequency bound and stabilizes every plant.

    The design-frequency set (:func:`design_frequency_gains`, exact at the
    loop's own phases) intersected with the stabilizing set
    (:func:`stabilizing_gains`).  The dense grid between design frequencies
    is not part of it: the checker judges that.

    Parameters
    ----------
    problem : qft.spec.Problem
        Plant set, design frequencies (rad/s) and specs.
    loop : qft.loop.Loop
        A continuous loop (``loop.controller`` an expression); other loop
        forms get None with the reason.

    Returns
    -------
    GainSet

    Example
    -------
    >>> import qft
    >>> problem, design = qft.load("specs/pitch.yaml")
    >>> g = admissible_gain(problem, design.loop())
    >>> g.contains_current, round(g.nearest(), 4)      # eq. 20 needs +3.61 dB at 20 rad/s
    (False, 1.516)
    """
    controller = getattr(loop, "controller", None)
    if controller is None or not hasattr(controller, "rational") or getattr(loop, "kind", "") != "continuous":
        kind = getattr(loop, "kind", "non-continuous")
        return GainSet(None, f"not computed for the {kind} loop (a continuous controller expression only)")
    C = controller.rational()
    batch = problem.plant.batch_rational() if hasattr(problem.plant, "batch_rational") else None
    if batch is not None:
        # every plant's coefficients at once (cached on the plant set; the checker's stability uses them
        # too): the loops' rows without a per-plant object
        if C.delay > 0 or np.any(batch.delay > 0):
            return GainSet(None, "a dead time in the loop: the stabilizing gain set is not computed exactly")
        from .batchrational import polymul_rows

        rows = batch.num.shape[0]
        N = polymul_rows(np.broadcast_to(np.asarray(C.num, float), (rows, np.size(C.num))), batch.num)
        D = polymul_rows(np.broadcast_to(np.asarray(C.den, float), (rows, np.size(C.den))), batch.den)
        width = max(N.shape[1], D.shape[1])
        N = np.c_[np.zeros((rows, width - N.shape[1])), N]
        D = np.c_[np.zeros((rows, width - D.shape[1])), D]
        df = design_frequency_gains(problem, loop)
        if not df:
            return GainSet(())                      # empty whatever the stabilizing set
        # the stabilizing set matters only inside df's hull: the pieces apart from it are not tested
        return GainSet(tuple(intersect_intervals(df, _stabilizing_gains_rows(N, D, (df[0][0], df[-1][1])))))
    rationals = [problem.plant.rational(i) for i in range(problem.plant.n_plants)]
    if C.delay > 0 or any(r.delay > 0 for r in rationals):
        return GainSet(None, "a dead time in the loop: the stabilizing gain set is not computed exactly")
    df = design_frequency_gains(problem, loop)
    st = stabilizing_gains(rationals, C)
    return GainSet(tuple(intersect_intervals(df, st)))


def dense_hint(problem, loop, spec, omega: float) -> tuple[float | None, str | None]:
    """The direction hint of a dense-grid failure of ``spec`` at ``omega`` (rad/s): ``(needed_db, text)``.

    The change of ``|L0|`` (every plant's loop moves with it) that meets the spec
    for *every* plant at that frequency, exact at the loop's phase there; for
    tracking with a prefilter, the change of ``|F|`` that puts every ``|F T|``
    inside ``[TL, TU]`` there (or, when the spread of ``|T|`` is wider than the
    corridor, the change of ``|L0|`` that narrows it).

    Returns
    -------
    (float or None, str or None)
        ``needed_db`` (positive: raise) and the hint in words; ``(None, text)``
        when no magnitude at that phase meets it.
    """
    w = np.array([float(omega)])
    P = problem.plant.freqresp(w)[:, 0]
    C = complex(loop.controller_response(w)[0])
    L0 = C * P[0]
    at = f"at {float(omega):.4g} rad/s"
    if spec.type == "tracking" and loop.has_prefilter:
        T = np.abs(C * P / (1 + C * P))
        F = abs(complex(loop.prefilter_response(w)[0]))
        tl, tu = abs(complex(spec.lower.freqresp(w)[0])), abs(complex(spec.upper.freqresp(w)[0]))
        lo_db, hi_db = _db(tl / (F * T.min())), _db(tu / (F * T.max()))
        if lo_db <= hi_db:
            need = needed_db(0.0, [(lo_db, hi_db)])
            return need, f"{direction_text(need, None, '|F|')} {at} (|F T| of every plant inside [TL, TU] there)"
        W = float(spec.limit(float(omega)))
        g = guidance_at("tracking", P, P[0], W, L0)
        return g.needed_db, (f"the spread of |T| is wider than the corridor {at}: "
                             f"{direction_text(g.needed_db, g.other_db)} to narrow it")
    W = float(spec.limit(float(omega)))
    g = guidance_at(spec.type, P, P[0], W, L0)
    return g.needed_db, f"{direction_text(g.needed_db, g.other_db)} {at} (every plant)"


def design_frequency_guidance(problem, loop, label: str = "all") -> list[Guidance | None]:
    """:class:`Guidance` of the nominal loop at every design frequency, for one spec label or ``"all"``.

    Exact at the loop's own phase (the bounds recomputed there, never read off
    a phase grid); None at a frequency where no spec of ``label`` applies.
    This is what the Nichols chart rings and annotates, and what the browser
    app shows beside each loop point.

    Parameters
    ----------
    problem : qft.spec.Problem
    loop : qft.loop.Loop
    label : str
        A spec label (``"stability"``, ``"tracking#2"``) or ``"all"`` (every spec together).

    Returns
    -------
    list of Guidance or None
        One entry per design frequency.
    """
    omega = problem.frequencies
    P = problem.plant.freqresp(omega)
    L0 = loop.controller_response(omega) * P[0]
    specs = [s for s in problem.specs if label in ("all", s.label)]
    if not specs:
        raise ValueError(f"no spec labelled {label!r}; the labels are {[s.label for s in problem.specs]}")
    out: list[Guidance | None] = []
    for j, w in enumerate(omega):
        flats = [forbidden_intervals(s.type, P[:, j], P[0, j], float(s.limit(float(w))), [float(np.angle(L0[j]))])
                 for s in specs if s.applies(omega)[j]]
        if not flats:
            out.append(None)
            continue
        _, lo, hi = union(*flats)
        out.append(guidance_from_intervals(_db(abs(complex(L0[j]))), lo, hi))
    return out
