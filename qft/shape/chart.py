"""The shaded forbidden region of one frequency (the rest of the chart geometry is :mod:`qft.chartgeom`)."""

from __future__ import annotations

import numpy as np

from ..bounds import Bounds

__all__ = ["forbidden_quads", "CLIP_DB"]

#: Ends of an open forbidden interval are drawn at this many dB (the chart clips them).
CLIP_DB = 400.0


def forbidden_quads(bounds: Bounds, label: str, omega_index: int) -> dict[str, np.ndarray]:
    """The forbidden region of one spec at one frequency as quads (one per phase and interval), dB clipped.

    Example
    -------
    >>> from qft.spec import load_spec
    >>> from qft.bounds import compute_bounds
    >>> q = forbidden_quads(compute_bounds(load_spec("specs/pitch.yaml"), phase_step_deg=5.0), "all", 5)
    >>> bool((q["top"] > q["bottom"]).all()), float(q["right"][0] - q["left"][0])
    (True, 5.0)
    """
    ph, lo, hi = bounds.select(label, omega_index)
    step = float(bounds.phase_deg[1] - bounds.phase_deg[0]) if bounds.phase_deg.size > 1 else 1.0
    return {"left": ph - step / 2, "right": ph + step / 2,
            "bottom": np.clip(lo, -CLIP_DB, CLIP_DB), "top": np.clip(hi, -CLIP_DB, CLIP_DB)}
