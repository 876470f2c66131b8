"""The Bode figure of an identified response with its coherence (matplotlib imported here only)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .estimate import FrequencyResponseEstimate

__all__ = ["plot_estimate"]


def plot_estimate(est: FrequencyResponseEstimate, min_coherence: float = 0.9, truth=None,
                  title: str = "") -> Figure:
    """Magnitude (dB), phase (deg) and coherence of ``est`` against omega (rad/s, log scale).

    Points below ``min_coherence`` are drawn hollow; ``truth`` (``omega -> complex``), if given,
    is drawn as a line (e.g. the simulator's true plant).

    Parameters
    ----------
    est : FrequencyResponseEstimate
    min_coherence : float
        The threshold drawn on the coherence axes.
    truth : callable, optional
        A reference response ``truth(omega) -> complex ndarray``.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Three axes sharing omega (not registered with pyplot).

    Example
    -------
    >>> from qft.identify.estimate import FrequencyResponseEstimate
    >>> w = np.logspace(0, 2, 5)
    >>> e = FrequencyResponseEstimate(w, 1 / (1j * w), np.ones(5), np.ones(5), np.ones(5), 1 / (1j * w),
    ...                               (1.0, 100.0), "--band", "rate", "rate")
    >>> len(plot_estimate(e).axes)
    3
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 8), dpi=110, layout="constrained")
    ax_m, ax_p, ax_c = fig.subplots(3, 1, sharex=True, height_ratios=[3, 3, 1.6])
    w, g = est.omega_rad_s, est.response
    ok = est.mask(min_coherence)
    phase = np.degrees(np.unwrap(np.angle(g)))
    if phase.size:
        phase -= 360.0 * np.ceil(phase[0] / 360.0)
    mag = 20 * np.log10(np.abs(g))
    for ax, v in ((ax_m, mag), (ax_p, phase)):
        ax.semilogx(w, v, "-", color="0.7", lw=0.8)
        ax.semilogx(w[ok], v[ok], "o", ms=3.5, color="C0", label=f"estimate, coherence >= {min_coherence:g}")
        if np.any(~ok):
            ax.semilogx(w[~ok], v[~ok], "o", ms=3.5, mfc="none", color="C3", label="coherence below")
    if truth is not None:
        wt = np.logspace(np.log10(w[0]), np.log10(w[-1]), 400)
        gt = np.asarray(truth(wt))
        pt = np.degrees(np.unwrap(np.angle(gt)))
        pt -= 360.0 * np.ceil(pt[0] / 360.0)
        if phase.size:
            pt += 360.0 * np.round((phase[0] - np.interp(w[0], wt, pt)) / 360.0)
        ax_m.semilogx(wt, 20 * np.log10(np.abs(gt)), "k--", lw=1, label="true plant")
        ax_p.semilogx(wt, pt, "k--", lw=1, label="true plant")
    ax_c.semilogx(w, est.coherence_ry, "-", color="C1", label="r -> y")
    ax_c.semilogx(w, est.coherence_ru, "-", color="C2", label="r -> u")
    ax_c.axhline(min_coherence, color="C3", lw=0.8, ls=":", label=f"threshold {min_coherence:g}")
    ax_c.set_ylim(0, 1.05)
    ax_m.set_ylabel(f"|P| (dB, {est.output} per {est.actuator_unit})")
    ax_p.set_ylabel("phase (deg)")
    ax_c.set_ylabel("coherence")
    ax_c.set_xlabel("omega (rad/s)")
    for ax in (ax_m, ax_p, ax_c):
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=7, loc="best")
    ax_m.set_title(title or f"identified plant: {est.signals.get('u', 'u')} -> {est.output} "
                   f"(indirect, S_ry / S_ru; band {est.band_rad_s[0]:.3g} .. {est.band_rad_s[1]:.3g} rad/s)")
    return fig
