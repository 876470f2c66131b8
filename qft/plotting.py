"""Nichols charts and template plots (the only module importing matplotlib).

Every function draws on an ``ax`` it is given (or on a new figure's axes)
and returns the axes; nothing depends on pyplot's current figure.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure

    from .bounds import Bounds
    from .loop import Design, Loop
    from .report import Report
    from .spec import Problem
    from .templates import TemplateSet
    from .timedomain import TimeValidation

__all__ = ["preload", "new_axes", "plot_templates", "plot_bounds", "plot_nichols", "nichols_figures", "time_figures",
           "plot_step_envelope", "plot_trajectories", "plot_time_series", "plot_all_cases", "mark_worst_excursion"]


#: Fixed margins of the charts with a legend on the right (figure fractions): a constrained layout
#: costs ~0.2 s per chart at save time, and these charts always have the same furniture.
CHART_MARGINS = dict(left=0.07, right=0.765, bottom=0.075, top=0.915)


def new_axes(figsize: tuple[float, float] = (11, 7.5), margins: dict | None = None) -> Axes:
    """A new figure (not registered with pyplot) and its axes.

    Parameters
    ----------
    figsize : (float, float)
        Figure width and height in inches (drawn at 110 dpi).
    margins : dict, optional
        Fixed ``subplots_adjust`` margins (e.g. :data:`CHART_MARGINS`) instead
        of the constrained layout.

    Returns
    -------
    matplotlib.axes.Axes
        The axes of a new :class:`matplotlib.figure.Figure` with a
        constrained layout.

    Example
    -------
    >>> ax = new_axes((4, 3))
    >>> [float(x) for x in ax.figure.get_size_inches()]
    [4.0, 3.0]
    """
    from matplotlib.figure import Figure

    if margins is not None:
        fig = Figure(figsize=figsize, dpi=110)
        fig.subplots_adjust(**margins)
    else:
        fig = Figure(figsize=figsize, dpi=110, layout="constrained")
    return fig.add_subplot()


def preload() -> None:
    """Import matplotlib's figure and Agg modules now (before charts are drawn in forked processes).

    :func:`qft.forkjobs.run_jobs` forks after this, so each child inherits the
    imported modules instead of importing them again at the same time.
    """
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401


#: Font size (points) of bound and loop labels.
LABEL_FONTSIZE = 8


def _char_size(ax: Axes, xlim, ylim, fontsize: float = LABEL_FONTSIZE) -> tuple[float, float]:
    """One character's width (deg) and height (dB) on ``ax`` for the view ``xlim`` x ``ylim``.

    The axes' final size is only known after layout; the estimate uses the
    figure size times the axes' share of it (about 0.74 x 0.82 with the legend
    on the right), which is what the labels need to avoid one another.
    """
    fig = ax.get_figure(root=True)
    w_in, h_in = fig.get_size_inches() if fig is not None else (11.0, 7.5)
    pos = ax.get_position()
    ax_w = max(w_in * min(pos.width, 0.7), 1.0)
    ax_h = max(h_in * min(pos.height, 0.84), 1.0)
    cw_in, ch_in = 0.62 * fontsize / 72, 1.25 * fontsize / 72
    return (xlim[1] - xlim[0]) * cw_in / ax_w, (ylim[1] - ylim[0]) * ch_in / ax_h


def _omega_text(w: float) -> str:
    return f"{w:g}"


def _kind(problem, loop) -> str:
    """The loop's form as a chart names it; a w-plane (``implementation:``) problem says its frequencies are ``nu``."""
    impl = getattr(problem, "implementation", None)
    if impl is None:
        return loop.kind
    return f"{impl.rate_hz:g} Hz, w-plane ν"


def plot_templates(templates: TemplateSet, ax: Axes | None = None) -> Axes:
    """Templates on the Nichols plane: points, convex outline and ω label per frequency, nominal hollow.

    Parameters
    ----------
    templates : qft.templates.TemplateSet
        The plant responses to draw.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on; default a new figure's (:func:`new_axes`).

    Returns
    -------
    matplotlib.axes.Axes
        The axes: phase in degrees (x) against magnitude in dB (y).

    Example
    -------
    A first-order lag at omega = 1/tau sits at (-45 deg, -3.01 dB):

    >>> from qft.templates import TemplateSet
    >>> t = TemplateSet(np.array([1.0]), np.array([[1 / (1j + 1)]]), (), np.zeros((1, 0)))
    >>> ax = plot_templates(t)
    >>> [round(float(x), 2) for x in ax.collections[0].get_offsets()[0]]
    [-45.0, -3.01]
    """
    from .chartgeom import colour, convex_outline

    ax = ax if ax is not None else new_axes(margins=dict(CHART_MARGINS, right=0.83, top=0.94))
    mag, ph = templates.mag_db, templates.phase_deg
    k = templates.nominal_index
    x_span = max(float(np.ptp(ph)), 1.0)
    y_span = max(float(np.ptp(mag)), 1.0)
    placed: list[tuple[float, float]] = []
    for j, w in enumerate(templates.omega):
        c = colour(j)
        ax.scatter(ph[:, j], mag[:, j], s=9, color=c, label=f"ω = {_omega_text(w)} rad/s", zorder=2)
        if np.ptp(ph[:, j]) <= 45.0:
            # the outline of a compact template (a resonance can split one into far-apart clusters,
            # whose hull would only mislead)
            x, y = convex_outline(ph[:, j], mag[:, j])
            ax.plot(x, y, "-", color=c, lw=0.9, alpha=0.8, gid="template-outline")
        ax.plot(ph[k, j], mag[k, j], "o", ms=8, mfc="none", mec="k", mew=1.3, zorder=3, gid="nominal")
        top = int(np.argmax(mag[:, j]))
        # labels of neighbouring templates step to the right instead of overprinting
        near = sum(abs(ph[top, j] - px) < 0.03 * x_span and abs(mag[top, j] - py) < 0.04 * y_span
                   for px, py in placed)
        placed.append((float(ph[top, j]), float(mag[top, j])))
        ax.annotate(f"{_omega_text(w)}", (ph[top, j], mag[top, j]), xytext=(18 * near, 5),
                    textcoords="offset points", ha="center", va="bottom", color=c, fontsize=LABEL_FONTSIZE,
                    fontweight="bold", gid="omega-label")
    ax.plot([], [], "o", ms=8, mfc="none", mec="k", mew=1.3, label="nominal plant")
    ax.set_xlabel("phase (deg)")
    ax.set_ylabel("magnitude (dB)")
    ax.set_title(f"plant templates: {templates.values.shape[0]} plants at {templates.omega.size} design "
                 "frequencies (labels in rad/s)")
    ax.grid(True, alpha=0.3)
    ax.margins(0.06)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return ax


def _loop_phase_window(phase_deg):
    """Shift an unwrapped phase curve by 360 k so its middle lies in [-360, 0]."""
    mid = np.median(phase_deg)
    return phase_deg - 360.0 * np.ceil(mid / 360.0) if mid > 0 or mid < -360 else phase_deg


def _polylines(bounds: Bounds, label: str, idx) -> list:
    from .chartgeom import bound_polylines

    out = []
    for j in idx:
        out += bound_polylines(*bounds.select(label, j), omega_index=j)
    return out


def plot_bounds(bounds: Bounds, label: str = "all", ax: Axes | None = None, ylim: tuple[float, float] | None = None,
                omega_indices: Sequence[int] | None = None, xlim: tuple[float, float] | None = None,
                shade: bool | None = None, avoid: Sequence[tuple[float, float, float, float]] = (),
                polylines: Sequence | None = None) -> Axes:
    """Bounds per design frequency as connected polylines: solid = stay above, dashed = stay below.

    Each frequency has one colour of a qualitative palette
    (:data:`qft.chartgeom.PALETTE`) and one label (its ω in rad/s) at an end
    of its bound, placed so that no two labels overlap; a frequency whose
    bound lies wholly outside the view is marked at the edge with its ω and
    an arrow.  Forbidden regions are shaded only when one frequency is drawn
    (``shade`` overrides).

    Parameters
    ----------
    bounds : qft.bounds.Bounds
        The bounds to draw.
    label : str
        A spec label or ``"all"`` (the intersection).
    ax : matplotlib.axes.Axes, optional
        Axes to draw on; default a new figure's.
    ylim, xlim : (float, float), optional
        Magnitude range in dB and phase range in degrees; default
        :func:`qft.chartgeom.default_view` of the bounds alone.
    omega_indices : sequence of int, optional
        Design frequencies (indices into ``bounds.omega``) to draw; default all.
    shade : bool, optional
        Shade the forbidden side; default only for a single frequency.
    avoid : sequence of (x0, y0, x1, y1)
        Boxes (data units) the labels must not cover.
    polylines : sequence of qft.chartgeom.Polyline, optional
        The bounds' polylines when already computed (:func:`qft.chartgeom.bound_polylines`).

    Returns
    -------
    matplotlib.axes.Axes
        Open-loop phase in degrees (x) against magnitude in dB (y).  Bound
        lines carry ``gid="bound-above"`` / ``"bound-below"``, labels
        ``gid="bound-label"``, edge markers ``gid="bound-clipped"``.

    Example
    -------
    >>> from qft.bounds import compute_bounds
    >>> from qft.spec import load_spec
    >>> ax = plot_bounds(compute_bounds(load_spec("specs/pitch.yaml"), 5.0), "stability")
    >>> [float(x) for x in ax.get_xlim()]
    [-360.0, 0.0]
    """
    from matplotlib.collections import PolyCollection

    from .chartgeom import clipped_bounds, colour, default_view, label_anchors, line_width

    ax = ax if ax is not None else new_axes(margins=CHART_MARGINS)
    idx = list(range(bounds.omega.size) if omega_indices is None else omega_indices)
    lines = list(polylines) if polylines is not None else _polylines(bounds, label, idx)
    if ylim is None or xlim is None:
        vx, vy = default_view([], [], lines)
        xlim = xlim if xlim is not None else vx
        ylim = ylim if ylim is not None else vy
    shade = len(idx) == 1 if shade is None else shade
    if shade:
        step = bounds.phase_deg[1] - bounds.phase_deg[0] if bounds.phase_deg.size > 1 else 1.0
        for j in idx:
            ph, lo, hi = bounds.select(label, j)
            if ph.size == 0:
                continue
            y0, y1 = np.clip(lo, ylim[0] - 1, ylim[1] + 1), np.clip(hi, ylim[0] - 1, ylim[1] + 1)
            x0, x1 = np.maximum(ph - step / 2, -360), np.minimum(ph + step / 2, 0)
            rects = np.stack([np.c_[x0, y0], np.c_[x1, y0], np.c_[x1, y1], np.c_[x0, y1]], axis=1)
            ax.add_collection(PolyCollection(list(rects), facecolors=[colour(j)], edgecolors="none", alpha=0.15,
                                             gid="forbidden-shade"))
    for p in lines:
        lw = line_width(p.omega_index)
        ax.plot(p.phase_deg, p.mag_db, "-" if p.side == "above" else "--", color=colour(p.omega_index),
                lw=lw if p.side == "above" else 0.8 * lw, gid=f"bound-{p.side}", zorder=2)
    texts = [_omega_text(w) for w in bounds.omega]
    cw, ch = _char_size(ax, xlim, ylim)
    for a in label_anchors(lines, texts, xlim, ylim, cw, ch, avoid):
        ax.annotate(a.text, a.target, xytext=(a.phase_deg, a.mag_db), textcoords="data", va="center", ha="left",
                    color=colour(a.omega_index), fontsize=LABEL_FONTSIZE, fontweight="bold", gid="bound-label",
                    zorder=6, bbox=dict(boxstyle="square,pad=0.1", fc="white", ec="none", alpha=0.8),
                    arrowprops=dict(arrowstyle="-", color=colour(a.omega_index), lw=0.6, alpha=0.7))
    taken: dict[str, list[tuple[float, float]]] = {"top": [], "bottom": []}
    for c in clipped_bounds(lines, ylim):
        top = c.edge == "top"
        y = ylim[1] if top else ylim[0]
        w = (len(texts[c.omega_index]) + 2.5) * cw
        x = min(max(c.phase_deg, xlim[0] + w / 2), xlim[1] - w / 2)
        for x0, x1 in sorted(taken[c.edge]):
            if x0 < x + w / 2 and x - w / 2 < x1:
                x = x1 + w / 2 + 0.5 * cw          # stack to the right of the marker already there
        taken[c.edge].append((x - w / 2, x + w / 2))
        ax.annotate(f"{texts[c.omega_index]} {'↑' if top else '↓'}", (x, y), xytext=(0, -3 if top else 3),
                    textcoords="offset points", ha="center", va="top" if top else "bottom",
                    color=colour(c.omega_index), fontsize=LABEL_FONTSIZE, fontweight="bold", gid="bound-clipped",
                    zorder=6, annotation_clip=False)
    for j in idx:
        ax.plot([], [], "-", color=colour(j), lw=line_width(j) + 0.6, label=f"{texts[j]} rad/s")
    ax.plot([], [], "k-", lw=1.4, label="stay above (solid)")
    ax.plot([], [], "k--", lw=1.2, label="stay below (dashed)")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_xticks(np.arange(-360, 1, 45))
    ax.set_xlabel("open-loop phase (deg)")
    ax.set_ylabel("open-loop magnitude (dB)")
    ax.set_title(f"QFT bounds: {label}")
    return ax


def _draw_m_circles(ax: Axes, xlim, ylim, cw: float, ch: float) -> list[tuple[float, float, float, float]]:
    """Draw the M-circles with their ``|T|`` labels; return the labels' boxes (data units)."""
    from .chartgeom import m_circles

    boxes = []
    for c in m_circles():
        for ph, mag in c.branches:
            ax.plot(ph, mag, "-", color="0.6", lw=0.6, alpha=0.7, zorder=1, gid="m-circle")
        x, y = c.label_at
        if xlim[0] <= x <= xlim[1] and ylim[0] <= y <= ylim[1] - 2.2 * ch:     # the top edge is for clipped bounds
            text = f"|T| {c.text}"
            ax.text(x, y, text, color="0.45", fontsize=6.5, ha="center", va="bottom", zorder=1,
                    gid="m-circle-label")
            w = 0.85 * len(text) * cw
            boxes.append((x - w / 2, y, x + w / 2, y + 0.9 * ch))
    return boxes


def _summary_title(problem, loop, label, report, fails) -> str:
    from .report import round_numbers

    what = "all specs" if label == "all" else label
    desc = round_numbers(loop.description, 4) if loop is not None else "no controller"
    if len(desc) > 70:
        desc = desc[:67] + "..."
    if report is not None:
        fails_r = report.failures()
        if label != "all":
            fails_r = [f for f in fails_r if f.startswith(label + " ")]
        verdict = "PASS" if not fails_r else "FAIL"
        why = f": {fails_r[0]}" + (f" (+{len(fails_r) - 1} more)" if len(fails_r) > 1 else "") if fails_r else ""
        if len(why) > 80:
            why = why[:77] + "..."
        head = f"{problem.name}: {what}; {verdict}{why}"
    elif loop is not None:
        n = f" at {len(fails)} design frequenc{'y' if len(fails) == 1 else 'ies'}" if fails else ""
        head = f"{problem.name}: {what}; {'PASS' if not fails else 'FAIL'}{n} (design frequencies only)"
    else:
        return f"{problem.name}: bounds, {what}"
    return f"{head}\nL0 = C P0, C(s) = {desc} [{_kind(problem, loop)}]"


def plot_nichols(problem: Problem, bounds: Bounds, loop: Loop | Design | None = None, label: str = "all",
                 ax: Axes | None = None, omega_dense: np.ndarray | None = None,
                 xlim: tuple[float, float] | None = None, ylim: tuple[float, float] | None = None,
                 report: Report | None = None) -> Axes:
    """The full chart: bounds, labelled M-circles and the nominal loop ``C P0`` of ``loop``.

    ``loop`` is a :class:`qft.loop.Loop` (or a :class:`qft.loop.Design`,
    drawn as its realized loop: the loop the checker judges); None draws the
    bounds only.  The loop is drawn over a dense frequency range; each
    design frequency is marked in its bound's colour with its ω beside it, and
    a point that violates its bound (recomputed exactly at the loop's own
    phase) is ringed in red with the change of ``|L0|`` it needs.  The default
    view (:func:`qft.chartgeom.default_view`) frames the loop's design-frequency
    points within +-30 dB of 0 dB and the bounds near them; bounds outside it
    are marked at the edge.

    Parameters
    ----------
    problem : qft.spec.Problem
        Supplies the nominal plant and the design frequencies (rad/s).
    bounds : qft.bounds.Bounds
        The bounds to draw.
    loop : qft.loop.Loop or qft.loop.Design, optional
        The loop whose nominal ``L0`` is drawn.
    label : str
        A spec label or ``"all"``.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on; default a new figure's.
    omega_dense : np.ndarray, optional
        Frequencies in rad/s for the loop curve (the design frequencies are
        added); default 2000 points from a decade below to a decade above them.
    xlim, ylim : (float, float), optional
        Phase window (deg) and magnitude window (dB), overriding the default view.
    report : qft.report.Report, optional
        The check of this loop: its verdict goes into the title.

    Returns
    -------
    matplotlib.axes.Axes
        Open-loop phase in degrees against magnitude in dB.  Loop markers carry
        ``gid="loop-point"``, their ω labels ``"loop-omega"``, red rings ``"fail-ring"``
        and their needed-dB texts ``"fail-needed"``.

    Example
    -------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import qft
    >>> from qft.bounds import compute_bounds
    >>> problem, design = qft.load("specs/pitch.yaml")
    >>> ax = plot_nichols(problem, compute_bounds(problem, 5.0), design)
    >>> [float(x) for x in ax.get_xlim()], [t.get_text() for t in ax.texts if t.get_gid() == "fail-needed"]
    ([-360.0, 0.0], ['+3.61 dB'])
    """
    from .chartgeom import colour, default_view
    from .check import as_loop
    from .guidance import design_frequency_guidance

    loop = None if loop is None else as_loop(loop)
    ax = ax if ax is not None else new_axes(margins=CHART_MARGINS)
    idx = list(range(bounds.omega.size))
    lines = _polylines(bounds, label, idx)
    fails: list[tuple[int, float | None]] = []
    avoid: list[tuple[float, float, float, float]] = []
    if loop is not None:
        w = np.geomspace(problem.frequencies.min() / 10, problem.frequencies.max() * 10, 2000) \
            if omega_dense is None else omega_dense
        w = np.union1d(w, problem.frequencies)
        lo, hi = problem.plant.band_of(0)          # a measured nominal: drawn on its measured band only
        w = w[(w >= lo) & (w <= hi)]
        L = loop.open_loop(problem.plant.nominal_only(), w)[0]
        mag = 20 * np.log10(np.abs(L))
        ph = _loop_phase_window(np.degrees(np.unwrap(np.angle(L))))
        at = np.searchsorted(w, problem.frequencies)
        vx, vy = default_view(ph[at], mag[at], lines)
        if report is not None and report.loop_kind == loop.kind:
            # the checker already has them, exact at the loop's own phase
            rows: Sequence[Any] = report.design_frequencies if label == "all" else \
                report.spec(label).design_frequencies
            fails = [(k, r.needed_db) for k, r in enumerate(rows)
                     if not r.passed and getattr(r, "applies", True)]
        else:
            guide = design_frequency_guidance(problem, loop, label)
            fails = [(k, g.needed_db) for k, g in enumerate(guide) if g is not None and g.needed_db != 0.0]
    else:
        vx, vy = default_view([], [], lines)
    xlim = xlim if xlim is not None else vx
    ylim = ylim if ylim is not None else vy
    cw, ch = _char_size(ax, xlim, ylim)
    if loop is not None:
        for k, j in enumerate(at):
            text = _omega_text(problem.frequencies[k])
            x0 = ph[j] + 1.2 * cw
            avoid.append((x0, mag[j] - 0.7 * ch, x0 + (len(text) + 1) * cw, mag[j] + 0.7 * ch))
    avoid += _draw_m_circles(ax, xlim, ylim, cw, ch)
    plot_bounds(bounds, label, ax=ax, ylim=ylim, xlim=xlim, shade=False, avoid=avoid, polylines=lines)
    if loop is not None:
        inview = (ph >= xlim[0] - 30) & (ph <= xlim[1] + 30)
        ax.plot(np.where(inview, ph, np.nan), mag, "k-", lw=1.5, label=f"nominal loop L0 ({_kind(problem, loop)})",
                zorder=4)
        for k, j in enumerate(at):
            ax.plot(ph[j], mag[j], "o", ms=7, mfc=colour(k), mec="k", zorder=5, gid="loop-point")
            if xlim[0] <= ph[j] <= xlim[1] and ylim[0] <= mag[j] <= ylim[1]:
                ax.annotate(_omega_text(problem.frequencies[k]), (ph[j], mag[j]), xytext=(6, 0),
                            textcoords="offset points", va="center", ha="left", fontsize=LABEL_FONTSIZE,
                            color="k", gid="loop-omega", zorder=7,
                            bbox=dict(boxstyle="square,pad=0.05", fc="white", ec="none", alpha=0.7))
        off = [(k, j) for k, j in enumerate(at) if not (ylim[0] <= mag[j] <= ylim[1])]
        for edge in ("top", "bottom"):
            ks = [(k, j) for k, j in off if (mag[j] > ylim[1]) == (edge == "top")]
            if ks:
                # the design-frequency points of the loop beyond the view, in one marker at the edge
                x = float(np.clip(np.mean([ph[j] for _, j in ks]), xlim[0] + 15, xlim[1] - 15))
                text = ", ".join(_omega_text(problem.frequencies[k]) for k, _ in ks)
                ax.annotate(f"L0 at {text} rad/s {'↑' if edge == 'top' else '↓'}", (x, ylim[1] if edge == "top"
                            else ylim[0]), xytext=(0, -14 if edge == "top" else 3), textcoords="offset points",
                            ha="center", va="top" if edge == "top" else "bottom", fontsize=LABEL_FONTSIZE,
                            color="k", gid="loop-clipped", zorder=7, annotation_clip=False,
                            bbox=dict(boxstyle="square,pad=0.1", fc="white", ec="none", alpha=0.8))
        for k, need in fails:
            j = at[k]
            ax.plot(ph[j], mag[j], "o", ms=17, mfc="none", mec="red", mew=2.0, zorder=6, gid="fail-ring")
            text = "nothing allowed" if need is None else f"{need:+.2f} dB"
            ax.annotate(text, (ph[j], mag[j]), xytext=(-10, 12 if (need or 0) >= 0 else -12),
                        textcoords="offset points", ha="right", va="center", color="red", fontsize=9,
                        fontweight="bold", gid="fail-needed", zorder=7,
                        bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="red", lw=0.6, alpha=0.9))
        if fails:
            ax.plot([], [], "o", ms=10, mfc="none", mec="red", mew=2.0, label="fails its bound (needed dB)")
    ax.plot([], [], "-", color="0.55", lw=0.6, label="M-circles: closed-loop |T| dB")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.grid(True, alpha=0.25)
    ax.set_title(_summary_title(problem, loop, label, report, fails), fontsize=10)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), title="design frequency")
    return ax


def _finish(ax, xlabel, ylabel, title, legend=True):
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend()
    return ax


def plot_step_envelope(t: np.ndarray, y: np.ndarray, lower: np.ndarray, upper: np.ndarray, ax: Axes | None = None,
                       title: str = "normalized pitch steps") -> Axes:
    """Normalized step responses of every case between the TL and TU step responses.

    Parameters
    ----------
    t : np.ndarray
        Times in s, ``(n_times,)``.
    y : np.ndarray
        Responses per unit step (a ratio), ``(n_cases, n_times)``.
    lower, upper : np.ndarray
        Step responses of TL and TU, ``(n_times,)``.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on; default a new 10 x 6 in figure's.
    title : str
        Axes title.

    Returns
    -------
    matplotlib.axes.Axes
        Time in s against response per commanded step.

    Example
    -------
    >>> t = np.linspace(0.0, 5.0, 51)
    >>> ax = plot_step_envelope(t, 1 - np.exp(-t)[None, :], 1 - np.exp(-t / 2), 1 - np.exp(-2 * t))
    >>> len(ax.lines)                    # 1 case, TL, TU and the legend's handle
    4
    """
    ax = ax if ax is not None else new_axes((10, 6))
    for row in y:
        ax.plot(t, row, color="tab:blue", lw=0.6, alpha=0.5)
    ax.plot(t, lower, "k--", lw=1.5, label="TL step")
    ax.plot(t, upper, "k-", lw=1.5, label="TU step")
    ax.plot([], [], color="tab:blue", label=f"{y.shape[0]} cases")
    return _finish(ax, "time after the step (s)", "pitch / commanded step", title)


def plot_trajectories(hist: dict[str, np.ndarray], ax: Axes | None = None, title: str = "XY trajectory") -> Axes:
    """Actual XY paths of every case and the desired path (of case 0), equal axes.

    Parameters
    ----------
    hist : dict of str to np.ndarray
        Simulation history: ``x``, ``y`` (actual) and ``xd``, ``yd``
        (desired) positions in m, each ``(n_cases, n_times)``.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on; default a new 8 x 8 in figure's.
    title : str
        Axes title.

    Returns
    -------
    matplotlib.axes.Axes
        X in m against Y in m.

    Example
    -------
    >>> a = np.linspace(0.0, 2 * np.pi, 50)[None, :]
    >>> hist = {"x": np.cos(a), "y": np.sin(a), "xd": np.cos(a), "yd": np.sin(a)}
    >>> plot_trajectories(hist).get_xlabel()
    'X (m)'
    """
    from matplotlib import colormaps

    ax = ax if ax is not None else new_axes((8, 8))
    n = hist["x"].shape[0]
    cmap = colormaps["viridis"]
    for k in range(n):
        ax.plot(hist["x"][k], hist["y"][k], color=cmap(k / max(n - 1, 1)), lw=0.6, alpha=0.6)
    ax.plot(hist["xd"][0], hist["yd"][0], "k--", lw=1.5, label="desired")
    # waypoints: where the desired path turns
    xd, yd = np.asarray(hist["xd"][0]), np.asarray(hist["yd"][0])
    d = np.c_[np.diff(xd), np.diff(yd)]
    moving = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) > 1e-9)
    heading = np.arctan2(d[moving, 1], d[moving, 0])
    # a turn between consecutive moving steps (the set point may pause at a corner)
    turn = moving[1:][np.abs(np.angle(np.exp(1j * np.diff(heading)))) > 0.5] if moving.size > 1 else moving[:0]
    wp = np.r_[0, turn, xd.size - 1]
    ax.plot(xd[wp], yd[wp], "s", ms=7, mfc="white", mec="k", zorder=4, label="waypoints")
    ax.plot([], [], color=cmap(0.5), label=f"actual, all {n} flown configurations")
    ax.set_aspect("equal")
    return _finish(ax, "X (m)", "Y (m)", title)


def plot_time_series(hist: dict[str, np.ndarray], names: Sequence[tuple[str, str]], case: int = 0,
                     ax: Axes | None = None, title: str = "", scale: float = 1.0, ylabel: str = "") -> Axes:
    """Chosen signals of one case against time (``names`` pairs: (key, label)).

    Parameters
    ----------
    hist : dict of str to np.ndarray
        Simulation history: ``t`` (times in s) and the signals, each
        ``(n_cases, n_times)``.
    names : sequence of (str, str)
        ``(key in hist, legend label)`` of each signal drawn.
    case : int
        The case (row) drawn.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on; default a new 11 x 5 in figure's.
    title, ylabel : str
        Axes title and y label (the unit after ``scale``).
    scale : float
        Factor applied to every signal (e.g. 180/pi for rad -> deg).

    Returns
    -------
    matplotlib.axes.Axes
        Time in s against the scaled signals.

    Example
    -------
    >>> hist = {"t": np.linspace(0.0, 1.0, 11)[None, :], "pitch": np.zeros((1, 11))}
    >>> len(plot_time_series(hist, [("pitch", "pitch")]).lines)
    1
    """
    units = []
    for _, label in names:
        u = label[label.rfind("(") + 1:label.rfind(")")] if label.endswith(")") and "(" in label else ylabel
        if u not in units:
            units.append(u)
    if ax is None and len(units) > 1:
        # one subplot per unit (N and N m never share an axis)
        from matplotlib.figure import Figure

        fig = Figure(figsize=(11, 2.6 * len(units) + 0.8), dpi=110, layout="constrained")
        axes = fig.subplots(len(units), 1, sharex=True)
        for a, u in zip(axes, units):
            for key, label in names:
                lu = label[label.rfind("(") + 1:label.rfind(")")] if label.endswith(")") and "(" in label else ylabel
                if lu == u:
                    a.plot(hist["t"][case], hist[key][case] * scale, label=label)
            _finish(a, "", u, "")
        axes[-1].set_xlabel("time (s)")
        axes[0].set_title(title)
        return axes[0]
    ax = ax if ax is not None else new_axes((11, 5))
    for key, label in names:
        ax.plot(hist["t"][case], hist[key][case] * scale, label=label)
    return _finish(ax, "time (s)", ylabel, title)


def plot_all_cases(hist: dict[str, np.ndarray], key: str, ax: Axes | None = None, title: str = "", scale: float = 1.0,
                   ylabel: str = "", events: Sequence[tuple[float, str]] = (),
                   attenuation: tuple[float, float] | None = None) -> Axes:
    """One signal of every case against time (no legend).

    Parameters
    ----------
    hist : dict of str to np.ndarray
        Simulation history: ``t`` (times in s) and ``key``, each
        ``(n_cases, n_times)``.
    key : str
        The signal drawn.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on; default a new 11 x 5 in figure's.
    title, ylabel : str
        Axes title and y label (the unit after ``scale``).
    scale : float
        Factor applied to the signal (e.g. 180/pi for rad -> deg).
    events : sequence of (float, str)
        Times in s to mark with a vertical line and a label (e.g. a disturbance's release and removal).
    attenuation : (float, float), optional
        ``(start_s, end_s)`` of the attenuation time, drawn as a span with its length.

    Returns
    -------
    matplotlib.axes.Axes
        Time in s against the scaled signal.

    Example
    -------
    >>> hist = {"t": np.tile(np.linspace(0.0, 1.0, 11), (3, 1)), "pitch": np.zeros((3, 11))}
    >>> len(plot_all_cases(hist, "pitch").lines)
    3
    """
    ax = ax if ax is not None else new_axes((11, 5))
    for k in range(hist[key].shape[0]):
        ax.plot(hist["t"][k], hist[key][k] * scale, color="tab:blue", lw=0.6, alpha=0.5)
    for t_s, text in events:
        ax.axvline(t_s, color="k", lw=0.8, ls=":", gid="event")
        ax.annotate(text, (t_s, 1.0), xycoords=("data", "axes fraction"), xytext=(3, -3), textcoords="offset points",
                    va="top", fontsize=8)
    if attenuation is not None:
        a, b = attenuation
        ax.axvspan(a, b, color="tab:orange", alpha=0.15, gid="attenuation")
        ax.annotate(f"attenuation time {b - a:.3g} s", ((a + b) / 2, 0.05), xycoords=("data", "axes fraction"),
                    ha="center", fontsize=8, color="tab:orange")
    return _finish(ax, "time (s)", ylabel, title, legend=False)


def mark_worst_excursion(ax: Axes, t: np.ndarray, y: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
    """Ring the largest excursion of ``y`` (cases x times) outside ``[lower, upper]`` on ``ax`` and write its size.

    The size is a fraction of the step; nothing is drawn when every case stays inside.
    """
    exc = np.maximum(y - upper[None, :], lower[None, :] - y)
    i, j = np.unravel_index(np.argmax(exc), exc.shape)
    if exc[i, j] <= 0:
        return
    ax.plot(t[j], y[i, j], "o", ms=13, mfc="none", mec="red", mew=1.8, zorder=5, gid="worst-excursion")
    edge = upper[j] if y[i, j] > upper[j] else lower[j]
    ax.plot([t[j], t[j]], [edge, y[i, j]], "-", color="red", lw=1.2, zorder=5)
    ax.annotate(f"worst excursion {exc[i, j]:.3g} of the step\nat t = {t[j]:.3g} s", (t[j], y[i, j]),
                xytext=(40, -45), textcoords="offset points", color="red", fontsize=9, gid="worst-excursion-text",
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="red", lw=0.6, alpha=0.9),
                arrowprops=dict(arrowstyle="-", color="red", lw=0.8))


def time_figures(tv: TimeValidation) -> dict[str, Figure | SubFigure]:
    """``{name: Figure}`` of a :class:`qft.timedomain.TimeValidation`: step envelope and disturbance step.

    The step envelope has the worst excursion ringed and, when the window is
    longer than the TL/TU time scale, a second panel with the whole window
    (slow tails); the disturbance chart has its peak marked.

    Parameters
    ----------
    tv : qft.timedomain.TimeValidation
        Step responses (times in s) of ``F T`` for every plant, the TL/TU
        steps and the plant-input disturbance steps.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        ``step_envelope`` and ``disturbance_step``.

    Example
    -------
    >>> import qft
    >>> from qft.timedomain import time_validation
    >>> problem, design = qft.load("specs/pitch_handshaped.yaml")
    >>> sorted(time_figures(time_validation(problem, design, points=200)))
    ['disturbance_step', 'step_envelope']
    """
    from matplotlib.figure import Figure

    verdict = "PASS" if tv.passed else "FAIL"
    long = 0 < tv.fine_points < tv.t.size
    fig = Figure(figsize=(11, 6.5 if not long else 9.0), dpi=110, layout="constrained")
    axes = fig.subplots(2, 1, height_ratios=(2.0, 1.2)) if long else [fig.add_subplot()]
    cut = tv.fine_points if long else tv.t.size
    ax = axes[0]
    t, y, lo, up = tv.t[:cut], tv.responses[:, :cut], tv.lower[:cut], tv.upper[:cut]
    plot_step_envelope(t, y, lo, up, ax=ax,
                       title=f"step responses of F T, {tv.n_plants} plants, against the TL/TU steps: {verdict}")
    mark_worst_excursion(ax, t, y, lo, up)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("output / reference step (-)")
    if long:
        # the slow tail: distance from the final value on a log scale, over the whole window
        ax2 = axes[1]
        with np.errstate(divide="ignore"):
            for row in tv.responses:
                ax2.semilogy(tv.t, np.abs(1 - row), color="tab:blue", lw=0.6, alpha=0.5)
            ax2.semilogy(tv.t, np.abs(1 - tv.lower), "k--", lw=1.2, label="TL step")
            ax2.semilogy(tv.t, np.abs(1 - tv.upper), "k-", lw=1.2, label="TU step")
        ax2.set_ylim(1e-7, 2)
        ax2.set_xlim(0, tv.t[-1])
        ax2.set_title(f"the whole window, {tv.duration_s:.3g} s ({tv.window_reason})", fontsize=9)
        for k, d in enumerate(tv.dipoles[:3]):
            ax2.text(0.99, 0.95 - 0.12 * k, d.text(), transform=ax2.transAxes, ha="right", va="top", fontsize=7.5,
                     color="darkred", bbox=dict(boxstyle="square,pad=0.1", fc="white", ec="none", alpha=0.8))
        ax2.set_xlabel("time (s)")
        ax2.set_ylabel("|1 - output| (-), log")
        ax2.grid(True, alpha=0.3, which="both")
        ax2.legend(fontsize=8, loc="lower left")
    figs: dict[str, Figure | SubFigure] = {"step_envelope": fig}
    ax = new_axes((10, 5))
    for row in tv.disturbance:
        ax.plot(tv.t, row, color="tab:red", lw=0.6, alpha=0.5)
    i, j = np.unravel_index(np.argmax(np.abs(tv.disturbance)), tv.disturbance.shape)
    ax.plot(tv.t[j], tv.disturbance[i, j], "o", ms=11, mfc="none", mec="k", mew=1.5, gid="disturbance-peak")
    ax.annotate(f"peak {tv.disturbance[i, j]:.3g} at t = {tv.t[j]:.3g} s", (tv.t[j], tv.disturbance[i, j]),
                xytext=(12, -14), textcoords="offset points", fontsize=9)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("plant output per unit input step (output units / input units)")
    ax.set_title(f"plant-input disturbance step, every plant ({tv.n_plants})"
                 + (f"; dead time {tv.delay_s:.3g} s simulated exactly" if tv.delay_s else ""))
    ax.grid(True, alpha=0.3)
    figs["disturbance_step"] = ax.figure
    return figs


def nichols_figures(problem: Problem, bounds: Bounds, loop: Loop | Design | None = None, charts: str = "all",
                    report: Report | None = None, xlim: tuple[float, float] | None = None,
                    ylim: tuple[float, float] | None = None) -> dict[str, Figure | SubFigure]:
    """``{name: Figure}``: ``nichols`` (every spec) and, with ``charts="all"``, ``nichols_<spec>`` per spec.

    Parameters
    ----------
    problem : qft.spec.Problem
        Supplies the nominal plant and the design frequencies (rad/s).
    bounds : qft.bounds.Bounds
        The bounds to draw.
    loop : qft.loop.Loop or qft.loop.Design, optional
        The loop drawn on every chart (see :func:`plot_nichols`).
    charts : {"all", "combined"}
        ``"combined"``: the one chart of every spec together; ``"all"``: also
        one chart per spec.
    report : qft.report.Report, optional
        The check of ``loop`` (its verdict goes into the titles).
    xlim, ylim : (float, float), optional
        The view (degrees, dB); default :func:`qft.chartgeom.default_view`.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        One chart per key; ``#`` in a label becomes ``_`` in its name.

    Example
    -------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> from qft.bounds import compute_bounds
    >>> from qft.spec import load_spec
    >>> problem = load_spec("specs/pitch.yaml")
    >>> list(nichols_figures(problem, compute_bounds(problem, 10.0)))
    ['nichols', 'nichols_stability', 'nichols_tracking', 'nichols_input_disturbance']
    """
    if charts not in ("all", "combined"):
        raise ValueError(f"charts: expected 'all' or 'combined', got {charts!r}")
    figs = {"nichols": plot_nichols(problem, bounds, loop, xlim=xlim, ylim=ylim, report=report).figure}
    if charts == "all":
        for label in bounds.labels[:-1]:
            figs["nichols_" + label.replace("#", "_")] = plot_nichols(problem, bounds, loop, label=label, xlim=xlim,
                                                                      ylim=ylim, report=report).figure
    return figs
