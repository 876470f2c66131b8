"""Nichols-chart geometry without matplotlib: bound polylines, label anchors, M-circles, the default view.

Everything a chart needs besides the drawing itself, as plain numbers, so
that :mod:`qft.plotting` (matplotlib) and the browser app (``qft shape``,
SVG/canvas) draw the same chart:

- :func:`bound_polylines` -- the edges of the forbidden regions of one
  frequency as connected polylines, each marked ``"above"`` (the loop must
  stay above it: drawn solid, the QFT Toolbox convention) or ``"below"``
  (stay below: dashed);
- :func:`label_anchors` -- one label position per frequency at a bound end,
  chosen so that no two labels overlap (given the character size in data units);
- :func:`m_circles` -- closed-loop ``|T| = M`` contours (dB) with label anchors;
- :func:`default_view` -- the magnitude/phase window that frames the loop's
  design-frequency points and the bound segments near them, and
  :func:`clipped_bounds` -- the frequencies whose bounds fall outside it;
- :data:`PALETTE` -- ten distinguishable colours (hex), one per design frequency.

Units: phase in degrees on [-360, 0], magnitude in dB.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["PALETTE", "DASHES", "colour", "line_width", "Polyline", "bound_polylines", "LabelAnchor", "label_anchors",
           "MCircle", "m_circles", "default_view", "ClippedBound", "clipped_bounds", "convex_outline"]

#: A qualitative palette of ten colours that stay distinguishable side by side
#: (Tableau 10, reordered so that neighbouring design frequencies differ in hue).
PALETTE: tuple[str, ...] = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd",
                            "#17becf", "#8c564b", "#e377c2", "#bcbd22", "#7f7f7f")

#: Line widths (points) cycled on top of the palette beyond ten frequencies: frequencies 0-9 draw at
#: 1.6, 10-19 at 2.8, 20-29 at 0.9 (:func:`line_width`).
DASHES: tuple[float, ...] = (1.6, 2.8, 0.9)


def line_width(index: int) -> float:
    """The bound line width (points) of the ``index``-th design frequency.

    >>> line_width(3), line_width(13)
    (1.6, 2.8)
    """
    return DASHES[(index // len(PALETTE)) % len(DASHES)]


def colour(index: int) -> str:
    """The palette colour of the ``index``-th design frequency (cycles after ten).

    >>> colour(0), colour(10)
    ('#1f77b4', '#1f77b4')
    """
    return PALETTE[index % len(PALETTE)]


@dataclass(frozen=True)
class Polyline:
    """One connected edge of a forbidden region at one design frequency.

    ``side`` is ``"above"`` when the loop must stay above the edge (the
    region below is forbidden: drawn solid) and ``"below"`` when it must stay
    below (dashed).  ``phase_deg`` and ``mag_db`` are the vertices, ascending
    in phase.
    """

    omega_index: int
    side: str
    phase_deg: np.ndarray
    mag_db: np.ndarray

    def to_dict(self) -> dict:
        return {"omega_index": self.omega_index, "side": self.side,
                "phase_deg": [float(x) for x in self.phase_deg], "mag_db": [float(x) for x in self.mag_db]}


def _chains(ph: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> list[tuple[str, list[tuple[float, float]]]]:
    """Link the interval edges of consecutive phases into chains (see :func:`bound_polylines`)."""
    phases = np.unique(ph)
    by_phase = [[int(i) for i in np.flatnonzero(ph == p)] for p in phases]       # intervals sorted by lo within a phase
    BIG = 1e300

    def overlaps(i, j):
        a0, a1 = max(lo[i], -BIG), min(hi[i], BIG)
        b0, b1 = max(lo[j], -BIG), min(hi[j], BIG)
        return a0 <= b1 and b0 <= a1

    nxt: dict[tuple[int, str], tuple[int, str]] = {}
    has_prev: set[tuple[int, str]] = set()
    step = float(np.min(np.diff(phases))) if phases.size > 1 else 1.0
    for k in range(phases.size - 1):
        if phases[k + 1] - phases[k] > 1.5 * step:
            continue                                            # a phase with nothing forbidden in between
        cur, new = by_phase[k], by_phase[k + 1]
        fwd = {i: [j for j in new if overlaps(i, j)] for i in cur}
        back = {j: [i for i in cur if overlaps(i, j)] for j in new}
        for i, js in fwd.items():
            if not js:
                continue
            first, last = js[0], js[-1]
            if back[first][0] == i:
                nxt[(i, "lo")] = (first, "lo")
                has_prev.add((first, "lo"))
            if back[last][-1] == i:
                nxt[(i, "hi")] = (last, "hi")
                has_prev.add((last, "hi"))
    out = []
    for i in range(ph.size):
        for end in ("lo", "hi"):
            node: tuple[int, str] = (i, end)
            if node in has_prev:
                continue
            pts = []
            while True:
                v = lo[node[0]] if node[1] == "lo" else hi[node[0]]
                pts.append((float(ph[node[0]]), float(v)))
                if node not in nxt:
                    break
                node = nxt[node]
            out.append(("below" if end == "lo" else "above", pts))
    return out


def bound_polylines(phase_deg: np.ndarray, lo_db: np.ndarray, hi_db: np.ndarray,
                    omega_index: int = 0) -> list[Polyline]:
    """The edges of one frequency's forbidden intervals as connected polylines.

    At each phase a forbidden interval ``lo < |L0| < hi`` has a lower edge
    (the loop must stay *below* it) and an upper edge (stay *above*).  Edges
    of consecutive phases are linked where their intervals overlap (the first
    overlapping interval carries the lower edge on, the last the upper one),
    so a multi-valued bound becomes several polylines; infinite ends are
    not drawn.  Where a closed region ends, its two edges are joined.

    Parameters
    ----------
    phase_deg, lo_db, hi_db : np.ndarray
        The forbidden intervals of one spec (or ``all``) at one frequency,
        as :meth:`qft.bounds.Bounds.select` returns them (phase in degrees,
        ends in dB, ``-inf``/``inf`` for open ends).
    omega_index : int
        Stored on each polyline.

    Returns
    -------
    list of Polyline
        Polylines of two or more vertices (``side`` ``"above"``/``"below"``).

    Example
    -------
    A forbidden band 0 to 10 dB over three phases: one upper and one lower edge:

    >>> ph = np.array([-190.0, -180.0, -170.0])
    >>> lines = bound_polylines(ph, np.zeros(3), np.full(3, 10.0))
    >>> sorted((p.side, p.phase_deg.size) for p in lines)
    [('above', 5), ('below', 3)]
    """
    ph = np.asarray(phase_deg, dtype=float)
    lo = np.asarray(lo_db, dtype=float)
    hi = np.asarray(hi_db, dtype=float)
    order = np.lexsort((lo, ph))
    ph, lo, hi = ph[order], lo[order], hi[order]
    out: list[Polyline] = []
    chains = _chains(ph, lo, hi)
    for side, pts in chains:
        arr = np.array(pts)
        keep = np.isfinite(arr[:, 1])
        # split at infinite vertices: an open end is not an edge
        runs = np.split(np.arange(arr.shape[0]), np.flatnonzero(np.diff(keep.astype(int)) != 0) + 1)
        for run in runs:
            if keep[run[0]]:
                out.append(Polyline(omega_index, side, arr[run, 0], arr[run, 1]))
    # close regions: an upper edge that starts (ends) where a lower edge starts (ends) at the same phase
    closed = []
    uppers = [p for p in out if p.side == "above"]
    lowers = [p for p in out if p.side == "below"]
    for u in uppers:
        ph_u, mag_u = list(u.phase_deg), list(u.mag_db)
        for lw in lowers:
            if lw.phase_deg[0] == ph_u[0] and lw.mag_db[0] <= mag_u[0]:
                ph_u.insert(0, ph_u[0])
                mag_u.insert(0, float(lw.mag_db[0]))
                break
        for lw in lowers:
            if lw.phase_deg[-1] == ph_u[-1] and lw.mag_db[-1] <= mag_u[-1]:
                ph_u.append(ph_u[-1])
                mag_u.append(float(lw.mag_db[-1]))
                break
        closed.append(Polyline(omega_index, "above", np.array(ph_u), np.array(mag_u)))
    result = closed + lowers
    return [p for p in result if p.phase_deg.size >= 2]


@dataclass(frozen=True)
class LabelAnchor:
    """Where one frequency's label goes: ``text`` at ``(phase_deg, mag_db)``, pointing at ``target``."""

    omega_index: int
    text: str
    phase_deg: float
    mag_db: float
    target: tuple[float, float]

    def box(self, char_w_deg: float, char_h_db: float) -> tuple[float, float, float, float]:
        """``(x0, y0, x1, y1)`` of the label's text box in data units (left-aligned, centred vertically)."""
        w = (len(self.text) + 0.6) * char_w_deg
        return (self.phase_deg, self.mag_db - 0.6 * char_h_db, self.phase_deg + w, self.mag_db + 0.6 * char_h_db)


def _overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def label_anchors(polylines: Sequence[Polyline], texts: Sequence[str], xlim: tuple[float, float],
                  ylim: tuple[float, float], char_w_deg: float | None = None,
                  char_h_db: float | None = None,
                  avoid: Sequence[tuple[float, float, float, float]] = ()) -> list[LabelAnchor]:
    """One label per frequency, at an end of its bound, placed so that no two labels overlap.

    Candidates for each frequency are the ends of its polylines inside the
    view (longest polyline first), each tried as is and nudged up or down in
    steps of a text height; the first box that overlaps no placed label
    (nor any box of ``avoid``) and lies inside the view wins.  Frequencies
    with no vertex in the view get no label here (see :func:`clipped_bounds`).

    Parameters
    ----------
    polylines : sequence of Polyline
        Every frequency's polylines (:func:`bound_polylines`).
    texts : sequence of str
        The label of each frequency (indexed by ``omega_index``), e.g. ``"20"``.
    xlim, ylim : (float, float)
        The view in degrees and dB.
    char_w_deg, char_h_db : float, optional
        The size of one character in data units; default the view over 110 and 42
        (an 8-point font on an 11 x 7.5 inch chart).
    avoid : sequence of (x0, y0, x1, y1)
        Boxes already taken (e.g. the loop's ω labels).

    Returns
    -------
    list of LabelAnchor
        At most one per frequency; their boxes do not overlap.

    Example
    -------
    >>> a = Polyline(0, "above", np.array([-200.0, -160.0]), np.array([5.0, 5.0]))
    >>> b = Polyline(1, "above", np.array([-200.0, -160.0]), np.array([5.5, 5.5]))
    >>> anchors = label_anchors([a, b], ["1", "2"], (-360, 0), (-20, 20))
    >>> boxes = [x.box(360 / 110, 40 / 42) for x in anchors]
    >>> len(anchors), _overlap(*boxes)
    (2, False)
    """
    cw = char_w_deg if char_w_deg is not None else (xlim[1] - xlim[0]) / 110
    ch = char_h_db if char_h_db is not None else (ylim[1] - ylim[0]) / 42
    placed: list[tuple[float, float, float, float]] = list(avoid)
    out: list[LabelAnchor] = []
    by_omega: dict[int, list[Polyline]] = {}
    for p in polylines:
        by_omega.setdefault(p.omega_index, []).append(p)

    def inside(x, y):
        return xlim[0] <= x <= xlim[1] and ylim[0] <= y <= ylim[1]

    for j in sorted(by_omega):
        text = texts[j]
        cands = []
        for p in sorted(by_omega[j], key=lambda q: -q.phase_deg.size):
            ok = (p.phase_deg >= xlim[0]) & (p.phase_deg <= xlim[1]) & (p.mag_db >= ylim[0]) & (p.mag_db <= ylim[1])
            idx = np.flatnonzero(ok)
            if idx.size == 0:
                continue
            for k in (idx[-1], idx[0], idx[idx.size // 2]):
                cands.append((float(p.phase_deg[k]), float(p.mag_db[k])))
        done = False
        for nudge in (0, 1, -1, 2, -2, 3, -3, 4, -4, 6, -6):
            for x, y in cands:
                w = (len(text) + 0.6) * cw
                x0 = x + 0.4 * cw if x + w < xlim[1] else x - w - 0.4 * cw
                y0 = y + nudge * 1.2 * ch
                anchor = LabelAnchor(j, text, x0, y0, (x, y))
                box = anchor.box(cw, ch)
                if not (inside(box[0], box[1]) and inside(box[2], box[3])):
                    continue
                if any(_overlap(box, b) for b in placed):
                    continue
                placed.append(box)
                out.append(anchor)
                done = True
                break
            if done:
                break
    return out


@dataclass(frozen=True)
class MCircle:
    """The closed-loop contour ``|L/(1+L)| = m_db`` on the Nichols plane (one or two branches)."""

    m_db: float
    branches: tuple[tuple[np.ndarray, np.ndarray], ...]    # (phase_deg, mag_db) per branch
    label_at: tuple[float, float]                          # where its label "m dB" sits

    @property
    def text(self) -> str:
        return f"{self.m_db:g} dB"


def m_circles(levels_db: Sequence[float] = (6.0, 3.0, 1.0, 0.5, 0.25, -1.0, -3.0, -6.0, -12.0, -20.0),
              center_deg: float = -180.0, n: int = 721) -> list[MCircle]:
    """Closed-loop magnitude contours ``|T| = M`` (dB) around the critical point ``(center_deg, 0 dB)``.

    With ``T = m e^{j theta}``, ``L = T/(1 - T)`` traces the contour as
    ``theta`` runs over ``(-pi, pi)``.  Contours with ``M > 0 dB`` are closed
    around the critical point; the others are open curves below it.

    Parameters
    ----------
    levels_db : sequence of float
        The ``|T|`` levels in dB.
    center_deg : float
        The critical point's phase (-180 for the window [-360, 0]).
    n : int
        Samples per contour.

    Returns
    -------
    list of MCircle
        Label anchors sit at the contour's highest point (``M > 0``) or at its
        rightmost point inside the window (``M < 0``).

    Example
    -------
    The 0 dB gain-margin point of ``|T| = 6 dB`` (T = 2): ``L = -2/3`` at -180 deg:

    >>> c = m_circles([20 * np.log10(2.0)])[0]
    >>> ph, mag = c.branches[0]
    >>> k = np.argmin(abs(ph + 180) + abs(mag - 20 * np.log10(2 / 3)))
    >>> round(float(mag[k]), 2)
    -3.52
    """
    out = []
    theta = np.linspace(-math.pi, math.pi, n)[1:-1]
    for m_db in levels_db:
        m = 10 ** (m_db / 20)
        if abs(m - 1.0) < 1e-12:
            continue
        T = m * np.exp(1j * theta)
        L = T / (1 - T)
        mag = 20 * np.log10(np.abs(L))
        ph = np.degrees(np.angle(L))          # (-180, 180]
        ph = np.where(ph > 0, ph - 360.0, ph) - (-180.0 - center_deg)
        # split where the phase jumps (wraps): contiguous branches
        cut = np.flatnonzero(np.abs(np.diff(ph)) > 90) + 1
        branches = []
        for seg in np.split(np.arange(ph.size), cut):
            if seg.size >= 2:
                o = seg[np.argsort(ph[seg])] if m < 1 else seg
                branches.append((ph[o], mag[o]))
        if m > 1:
            k = int(np.argmax(mag))
            label = (float(ph[k]), float(mag[k]))
        else:
            # the right end of the open contour, at phase center + 150 deg or the nearest point
            k = int(np.argmin(np.abs(ph - (center_deg + 150.0))))
            label = (float(ph[k]), float(mag[k]))
        out.append(MCircle(float(m_db), tuple(branches), label))
    return out


def default_view(loop_phase_deg: Sequence[float], loop_mag_db: Sequence[float],
                 polylines: Sequence[Polyline] = (), near_db: float = 10.0, span_db: float = 30.0,
                 min_height_db: float = 40.0) -> tuple[tuple[float, float], tuple[float, float]]:
    """The chart window ``(xlim, ylim)`` that frames the crossover region.

    The loop's design-frequency points within ``+-span_db`` of 0 dB set the
    magnitude range (all points, clipped to that band, when none lies in it),
    padded by ``near_db``; the vertices of bound segments within ``near_db``
    of that range (and in the phase window) extend it by at most another
    ``near_db``.  The phase window is [-360, 0] (the loop's points always fit).

    Parameters
    ----------
    loop_phase_deg, loop_mag_db : sequence of float
        The nominal loop at the design frequencies (degrees, dB).
    polylines : sequence of Polyline
        The bounds drawn.
    near_db, span_db, min_height_db : float
        Padding, the band around 0 dB that counts, and the least height (dB).

    Returns
    -------
    ((float, float), (float, float))
        ``(xlim in degrees, ylim in dB)``.

    Example
    -------
    >>> default_view([-200, -150, -120, -100], [60, 20, 5, -15])
    ((-360.0, 0.0), (-25.0, 30.0))
    """
    mag = np.asarray(loop_mag_db, dtype=float)
    finite = mag[np.isfinite(mag)]
    inband = finite[np.abs(finite) <= span_db]
    if inband.size == 0:
        inband = np.clip(finite, -span_db, span_db) if finite.size else np.array([0.0])
    lo, hi = float(inband.min()) - near_db, float(inband.max()) + near_db
    ext_lo, ext_hi = lo, hi
    for p in polylines:
        v = p.mag_db[(p.mag_db >= lo - near_db) & (p.mag_db <= hi + near_db)]
        if v.size:
            ext_lo, ext_hi = min(ext_lo, float(v.min())), max(ext_hi, float(v.max()))
    lo, hi = max(ext_lo, lo - near_db), min(ext_hi, hi + near_db)
    if hi - lo < min_height_db:
        mid = (hi + lo) / 2
        lo, hi = mid - min_height_db / 2, mid + min_height_db / 2
    return (-360.0, 0.0), (float(math.floor(lo)), float(math.ceil(hi)))


@dataclass(frozen=True)
class ClippedBound:
    """A frequency whose bound lies (partly) outside the view: marked at the edge with its ω.

    ``edge`` is ``"top"`` or ``"bottom"``; ``phase_deg`` where the marker goes
    (the bound's nearest vertex); ``beyond_db`` how far outside the hidden part reaches.
    """

    omega_index: int
    edge: str
    phase_deg: float
    beyond_db: float


def clipped_bounds(polylines: Sequence[Polyline], ylim: tuple[float, float]) -> list[ClippedBound]:
    """Frequencies whose bound vertices all lie above (or all below) the view: one marker each.

    Example
    -------
    >>> p = Polyline(3, "above", np.array([-200.0, -180.0, -160.0]), np.array([80.0, 90.0, 80.0]))
    >>> clipped_bounds([p], (-20.0, 30.0))
    [ClippedBound(omega_index=3, edge='top', phase_deg=-180.0, beyond_db=60.0)]
    """
    by: dict[int, list[Polyline]] = {}
    for p in polylines:
        by.setdefault(p.omega_index, []).append(p)
    out = []
    for j, ps in sorted(by.items()):
        ph = np.concatenate([p.phase_deg for p in ps])
        mag = np.concatenate([p.mag_db for p in ps])
        if np.any((mag >= ylim[0]) & (mag <= ylim[1])):
            continue
        if np.all(mag > ylim[1]):
            k = int(np.argmax(mag))
            out.append(ClippedBound(j, "top", float(ph[k]), float(mag[k] - ylim[1])))
        elif np.all(mag < ylim[0]):
            k = int(np.argmin(mag))
            out.append(ClippedBound(j, "bottom", float(ph[k]), float(ylim[0] - mag[k])))
        else:
            # straddles the view without a vertex in it: mark at the top
            k = int(np.argmin(np.abs(mag - ylim[1])))
            out.append(ClippedBound(j, "top", float(ph[k]), float(mag[k] - ylim[1])))
    return out


def convex_outline(phase_deg: np.ndarray, mag_db: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The closed convex outline of a template's points on the Nichols plane (degrees, dB).

    Example
    -------
    >>> x, y = convex_outline(np.array([0.0, 1.0, 0.0, 1.0, 0.5]), np.array([0.0, 0.0, 1.0, 1.0, 0.5]))
    >>> x.size                       # 4 corners and the first again
    5
    """
    pts = sorted(set(zip(np.asarray(phase_deg, dtype=float).tolist(), np.asarray(mag_db, dtype=float).tolist())))
    if len(pts) <= 2:
        arr = np.array(pts + pts[:1])
        return arr[:, 0], arr[:, 1]

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def chain(seq):
        h: list = []
        for p in seq:
            while len(h) >= 2 and cross(h[-2], h[-1], p) <= 0:
                h.pop()
            h.append(p)
        return h

    hull = chain(pts)[:-1] + chain(pts[::-1])[:-1]
    arr = np.array(hull + hull[:1])
    return arr[:, 0], arr[:, 1]
