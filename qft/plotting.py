"""Nichols charts and template plots (the only module importing matplotlib).

Every function draws on an ``ax`` it is given (or on a new figure's axes)
and returns the axes; nothing depends on pyplot's current figure.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure

    from .bounds import Bounds
    from .loop import Design, Loop
    from .spec import Problem
    from .templates import TemplateSet
    from .timedomain import TimeValidation

__all__ = ["new_axes", "plot_templates", "plot_bounds", "plot_nichols"]


def new_axes(figsize: tuple[float, float] = (11, 7.5)) -> Axes:
    """A new figure (not registered with pyplot) and its axes.

    Parameters
    ----------
    figsize : (float, float)
        Figure width and height in inches (drawn at 110 dpi).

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

    fig = Figure(figsize=figsize, dpi=110, layout="constrained")
    return fig.add_subplot()


def _colours(n):
    from matplotlib import colormaps

    cmap = colormaps["turbo"]
    return [cmap(0.05 + 0.9 * k / max(n - 1, 1)) for k in range(n)]


def plot_templates(templates: TemplateSet, ax: Axes | None = None) -> Axes:
    """Templates on the Nichols plane, one colour per frequency, nominal marked.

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
    ax = ax if ax is not None else new_axes()
    mag, ph = templates.mag_db, templates.phase_deg
    for j, (w, c) in enumerate(zip(templates.omega, _colours(templates.omega.size))):
        ax.scatter(ph[:, j], mag[:, j], s=10, color=c, label=f"{w:g} rad/s")
        k = templates.nominal_index
        ax.scatter(ph[k, j], mag[k, j], s=60, marker="x", color="k", zorder=3)
    ax.scatter([], [], s=60, marker="x", color="k", label="nominal plant")
    ax.set_xlabel("phase (deg)")
    ax.set_ylabel("magnitude (dB)")
    ax.set_title(f"plant templates ({templates.values.shape[0]} plants)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return ax


def _loop_phase_window(phase_deg):
    """Shift an unwrapped phase curve by 360 k so its middle lies in [-360, 0]."""
    mid = np.median(phase_deg)
    return phase_deg - 360.0 * np.ceil(mid / 360.0) if mid > 0 or mid < -360 else phase_deg


def plot_bounds(bounds: Bounds, label: str = "all", ax: Axes | None = None, ylim: tuple[float, float] | None = None,
                omega_indices: Sequence[int] | None = None) -> Axes:
    """Forbidden regions (shaded) and their edges per design frequency.

    The shaded side of each edge is forbidden for the nominal loop; labels
    name the frequency in rad/s.

    Parameters
    ----------
    bounds : qft.bounds.Bounds
        The bounds to draw.
    label : str
        A spec label or ``"all"`` (the intersection).
    ax : matplotlib.axes.Axes, optional
        Axes to draw on; default a new figure's.
    ylim : (float, float), optional
        Magnitude range in dB; default the finite bound edges +-10 dB
        (-40 to 40 dB without any).  Open ends are clipped to it.
    omega_indices : sequence of int, optional
        Design frequencies (indices into ``bounds.omega``) to draw; default all.

    Returns
    -------
    matplotlib.axes.Axes
        Open-loop phase in degrees on [-360, 0] (x) against magnitude in dB (y).

    Example
    -------
    >>> from qft.bounds import compute_bounds
    >>> from qft.spec import load_spec
    >>> ax = plot_bounds(compute_bounds(load_spec("specs/pitch.yaml"), 5.0), "stability")
    >>> [float(x) for x in ax.get_xlim()]
    [-360.0, 0.0]
    """
    from matplotlib.collections import PolyCollection

    ax = ax if ax is not None else new_axes()
    idx = range(bounds.omega.size) if omega_indices is None else omega_indices
    colours = _colours(bounds.omega.size)
    step = bounds.phase_deg[1] - bounds.phase_deg[0] if bounds.phase_deg.size > 1 else 1.0
    finite = np.concatenate([bounds.lo_db[np.isfinite(bounds.lo_db)], bounds.hi_db[np.isfinite(bounds.hi_db)]])
    lo_clip, hi_clip = ylim if ylim is not None else (
        (finite.min() - 10, finite.max() + 10) if finite.size else (-40, 40))
    for j in idx:
        ph, lo, hi = bounds.select(label, j)
        c = colours[j]
        if ph.size == 0:
            continue
        y0, y1 = np.clip(lo, lo_clip, hi_clip), np.clip(hi, lo_clip, hi_clip)
        x0, x1 = np.maximum(ph - step / 2, -360), np.minimum(ph + step / 2, 0)
        rects = np.stack([np.c_[x0, y0], np.c_[x1, y0], np.c_[x1, y1], np.c_[x0, y1]], axis=1)
        ax.add_collection(PolyCollection(list(rects), facecolors=[c], edgecolors="none", alpha=0.08))
        for edge in (lo, hi):
            ok = np.isfinite(edge)
            ax.plot(ph[ok], edge[ok], ".", ms=1.6, color=c)
        top = np.where(np.isfinite(hi), hi, np.where(np.isfinite(lo), lo, np.nan))
        if np.any(np.isfinite(top)):
            k = np.nanargmax(np.where(np.isfinite(top), top, -np.inf))
            ax.annotate(f"{bounds.omega[j]:g}", (ph[k], top[k]), color=c, fontsize=8, fontweight="bold",
                        xytext=(2, 3), textcoords="offset points")
        ax.plot([], [], "-", color=c, lw=3, alpha=0.6, label=f"{bounds.omega[j]:g} rad/s")
    ax.set_xlim(-360, 0)
    ax.set_ylim(lo_clip, hi_clip)
    ax.set_xticks(np.arange(-360, 1, 45))
    ax.set_xlabel("open-loop phase (deg)")
    ax.set_ylabel("open-loop magnitude (dB)")
    ax.set_title(f"QFT bounds: {label} (shaded = forbidden for the nominal loop)")
    return ax


def plot_nichols(problem: Problem, bounds: Bounds, loop: Loop | Design | None = None, label: str = "all",
                 ax: Axes | None = None, omega_dense: np.ndarray | None = None) -> Axes:
    """The full chart: bounds, M-circle grid and the nominal loop ``C P0`` of ``loop``.

    ``loop`` is a :class:`qft.loop.Loop` (or a :class:`qft.loop.Design`,
    drawn as its realized loop: the loop the checker judges); None draws the
    bounds only.  The loop is drawn over a dense frequency range; the design
    frequencies are marked on it in their bound's colour.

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

    Returns
    -------
    matplotlib.axes.Axes
        Open-loop phase in degrees on [-360, 0] against magnitude in dB, with
        the closed-loop M-circle grid.

    Example
    -------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import qft
    >>> from qft.bounds import compute_bounds
    >>> problem, design = qft.load("specs/pitch.yaml")
    >>> ax = plot_nichols(problem, compute_bounds(problem, 5.0), design)
    >>> [float(x) for x in ax.get_xlim()]
    [-360.0, 0.0]
    """
    import control

    from .check import as_loop

    loop = None if loop is None else as_loop(loop)
    ax = ax if ax is not None else new_axes()
    colours = _colours(bounds.omega.size)
    ylim = None
    if loop is not None:
        w = np.geomspace(problem.frequencies.min() / 10, problem.frequencies.max() * 10, 2000) \
            if omega_dense is None else omega_dense
        w = np.union1d(w, problem.frequencies)
        L = loop.open_loop(problem.plant, w)[0]
        mag = 20 * np.log10(np.abs(L))
        ph = _loop_phase_window(np.degrees(np.unwrap(np.angle(L))))
        at = np.searchsorted(w, problem.frequencies)
        finite = np.concatenate([bounds.lo_db[np.isfinite(bounds.lo_db)], bounds.hi_db[np.isfinite(bounds.hi_db)]])
        lo = min(finite.min() if finite.size else 0, mag[at].min()) - 10
        hi = max(finite.max() if finite.size else 0, mag[at].max()) + 10
        ylim = (lo, hi)
    plot_bounds(bounds, label, ax=ax, ylim=ylim)
    control.nichols_grid(ax=ax, label_cl_phases=False)
    if loop is not None:
        ax.plot(ph, mag, "k-", lw=1.4, label=f"nominal loop L0 = C P0 ({loop.kind})")
        for k, j in enumerate(at):
            ax.plot(ph[j], mag[j], "o", ms=7, mfc=colours[k], mec="k", zorder=4)
    ax.set_xlim(-360, 0)
    ax.set_ylim(*(ylim if ylim is not None else ax.get_ylim()))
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
    ax = ax if ax is not None else new_axes((8, 8))
    for k in range(hist["x"].shape[0]):
        ax.plot(hist["x"][k], hist["y"][k], color="tab:blue", lw=0.5, alpha=0.4)
    ax.plot(hist["xd"][0], hist["yd"][0], "k--", lw=1.5, label="desired")
    ax.plot([], [], color="tab:blue", label=f"actual ({hist['x'].shape[0]} cases)")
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
    ax = ax if ax is not None else new_axes((11, 5))
    for key, label in names:
        ax.plot(hist["t"][case], hist[key][case] * scale, label=label)
    return _finish(ax, "time (s)", ylabel, title)


def plot_all_cases(hist: dict[str, np.ndarray], key: str, ax: Axes | None = None, title: str = "", scale: float = 1.0,
                   ylabel: str = "") -> Axes:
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
    return _finish(ax, "time (s)", ylabel, title, legend=False)


def time_figures(tv: TimeValidation) -> dict[str, Figure | SubFigure]:
    """``{name: Figure}`` of a :class:`qft.timedomain.TimeValidation`: step envelope and disturbance step.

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
    >>> problem, design = qft.load("specs/pitch.yaml")
    >>> sorted(time_figures(time_validation(problem, design, points=200)))
    ['disturbance_step', 'step_envelope']
    """
    ax = plot_step_envelope(tv.t, tv.responses, tv.lower, tv.upper,
                            title=f"step responses of F T, {tv.n_plants} plants, vs TL/TU steps")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("output / reference step")
    figs = {"step_envelope": ax.figure}
    ax = new_axes((10, 5))
    for row in tv.disturbance:
        ax.plot(tv.t, row, color="tab:red", lw=0.6, alpha=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("output per unit input-disturbance step")
    ax.set_title("plant-input disturbance step, every plant")
    ax.grid(True, alpha=0.3)
    figs["disturbance_step"] = ax.figure
    return figs


def nichols_figures(problem: Problem, bounds: Bounds,
                    loop: Loop | Design | None = None) -> dict[str, Figure | SubFigure]:
    """``{name: Figure}``: ``nichols`` (every spec) and ``nichols_<spec>`` (one per spec), of ``loop``.

    Parameters
    ----------
    problem : qft.spec.Problem
        Supplies the nominal plant and the design frequencies (rad/s).
    bounds : qft.bounds.Bounds
        The bounds to draw.
    loop : qft.loop.Loop or qft.loop.Design, optional
        The loop drawn on every chart (see :func:`plot_nichols`).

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
    figs = {"nichols": plot_nichols(problem, bounds, loop).figure}
    for label in bounds.labels[:-1]:
        figs["nichols_" + label.replace("#", "_")] = plot_nichols(problem, bounds, loop, label=label).figure
    return figs
