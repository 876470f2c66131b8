"""Flight metrics: MSE (eq. 22a), error average deviation (eq. 22b), per-scenario metrics, step envelope."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

__all__ = ["mse", "error_average_deviation", "scenario_metrics", "step_envelope", "StepEnvelope",
           "STEP_TOLERANCE", "step_verdict", "distribution", "case_distributions", "PERCENTILES"]

#: Percentiles of a Monte-Carlo metric's distribution (linear interpolation between order statistics).
PERCENTILES = (5, 50, 95)

#: A normalized step response counts as inside the TL/TU envelope when it leaves it by at most this
#: (round-off of the envelope's own evaluation, not a design margin).
STEP_TOLERANCE = 1e-12

#: Attenuation threshold: |pitch| must stay below this fraction of its peak while the mass hangs.
_ATTENUATION_FRACTION = 0.1
#: How long (s) the pendulum's mass hangs after its release (as :func:`~qft.flight.scenarios.pendulum_torque`).
_HANG_S = 1.0


def mse(desired, actual) -> np.ndarray:
    """eq. 22a, per case: ``mean((d - a)^2)`` over time (axis -1), in the squared units of the inputs.

    Example
    -------
    >>> float(mse([[1.0, 2.0, 3.0]], [[1.0, 1.0, 1.0]])[0])
    1.6666666666666667
    """
    return np.mean((np.asarray(desired) - np.asarray(actual)) ** 2, axis=-1)


def error_average_deviation(desired, actual) -> np.ndarray:
    """eq. 22b, per case: ``mean(|e - mean(e)|)`` with ``e = d - a`` over time (axis -1), in the inputs' units.

    Example
    -------
    >>> float(error_average_deviation([[1.0, 2.0, 3.0]], [[1.0, 1.0, 1.0]])[0])
    0.6666666666666666
    """
    e = np.asarray(desired) - np.asarray(actual)
    return np.mean(np.abs(e - e.mean(axis=-1, keepdims=True)), axis=-1)


def scenario_metrics(scenario: str, h: Mapping, cases: Sequence[dict], sc: Mapping) -> dict:
    """Metrics of one flight of the family.

    Parameters
    ----------
    scenario : str
        ``'step'``, ``'disturbance'`` or ``'square'``.
    h : mapping
        Time histories (arrays ``(n_cases, n_samples)``, SI units and rad).
    cases : sequence of dict
        One description per case (``amplitude_deg`` for steps).
    sc : mapping
        The scenario flown (``t_step``, ``t_release``).

    Returns
    -------
    dict
        ``{"scenario", "cases", ...}``: for ``step`` the normalized responses ``_y`` against time after the
        step ``_t`` (s) for :func:`step_envelope`; for ``disturbance`` per-case ``peak_deg`` and
        ``attenuation_s`` and a summary; for ``square`` MSE and average deviation per axis (m^2, deg^2).
    """
    out: dict[str, Any] = {"scenario": scenario, "cases": []}
    if scenario == "step":
        t = h["t"][0]
        amp = np.array([c["amplitude_deg"] for c in cases])
        y = np.degrees(h["pitch"]) / amp[:, None]
        out["normalized"] = True
        out["_y"] = y
        out["_t"] = t - sc["t_step"]
        return out
    if scenario == "disturbance":
        t = h["t"][0]
        th = np.degrees(h["pitch"])
        after = t >= sc["t_release"]
        hang = after & (t <= sc["t_release"] + _HANG_S)
        peak = np.abs(th[:, hang]).max(axis=1)
        times = []
        for k in range(th.shape[0]):
            above = np.flatnonzero(np.abs(th[k, hang]) > _ATTENUATION_FRACTION * peak[k])
            times.append(float(t[hang][above[-1]] - sc["t_release"]) if above.size else 0.0)
        for c, p, a in zip(cases, peak, times):
            out["cases"].append({**c, "peak_deg": float(p), "attenuation_s": a})
        out["summary"] = {"peak_deg_max": float(peak.max()), "attenuation_s_max": float(max(times)),
                          "release_s": float(sc["t_release"]), "hang_s": float(_HANG_S),
                          "attenuation_definition": "time after release until |pitch| stays below 10 % of its "
                                                    "peak while the mass hangs"}
        return out
    rows: dict[str, dict] = {}
    per_case: list[dict] = [{} for _ in cases]
    for axis, d, act, scale in (("x_m", "xd", "x", 1.0), ("y_m", "yd", "y", 1.0), ("z_m", "zd", "z", 1.0),
                              ("roll_deg", "roll_d", "roll", 180 / math.pi),
                              ("pitch_deg", "pitch_d", "pitch", 180 / math.pi)):
        m = mse(h[d] * scale, h[act] * scale)
        e = error_average_deviation(h[d] * scale, h[act] * scale)
        rows[axis] = {"mse_mean": float(m.mean()), "mse_max": float(m.max()), "avg_dev_mean": float(e.mean())}
        for vals, mm, ee in zip(per_case, m, e):
            vals[axis] = (float(mm), float(ee))
    for c, vals in zip(cases, per_case):
        out["cases"].append({**c, **{f"{k}_mse": v[0] for k, v in vals.items()},
                             **{f"{k}_avg_dev": v[1] for k, v in vals.items()}})
    out["summary"] = rows
    return out


class StepEnvelope(NamedTuple):
    """Normalized step responses against the TL/TU step envelope (a tuple, as it always unpacked)."""

    t_s: np.ndarray          #: (n_samples,) time after the step (s)
    responses: np.ndarray    #: (n_cases, n_samples) pitch / amplitude
    lower: np.ndarray        #: (n_samples,) step response of TL
    upper: np.ndarray        #: (n_samples,) step response of TU
    excursion: np.ndarray    #: (n_cases,) largest distance outside [lower, upper] (of the step)


def step_envelope(metrics: Mapping, design_problem) -> StepEnvelope:
    """Worst excursion of the normalized step responses outside the TL/TU step envelope.

    Parameters
    ----------
    metrics : mapping
        The step metrics of :func:`scenario_metrics` (``_t`` in s, ``_y`` normalized).
    design_problem : qft.Problem
        The design spec; its tracking spec gives TL and TU.

    Returns
    -------
    StepEnvelope
        ``(t_s, responses, lower, upper, excursion)`` from the step on (``t_s >= 0``).
    """
    import control

    spec = next(s for s in design_problem.specs if s.type == "tracking")
    t = metrics["_t"]
    keep = t >= 0
    tt = t[keep]
    lo = control.step_response(control.tf(spec.lower.rational().num, spec.lower.rational().den), tt).outputs
    up = control.step_response(control.tf(spec.upper.rational().num, spec.upper.rational().den), tt).outputs
    y = metrics["_y"][:, keep]
    excursion = np.maximum(y - up, lo - y).max(axis=1)
    return StepEnvelope(tt, y, lo, up, excursion)


def step_verdict(excursion: np.ndarray) -> dict:
    """The step scenario's metrics.json: per-case excursion and inside flag, and the verdict.

    Parameters
    ----------
    excursion : ndarray, shape (n_cases,)
        From :func:`step_envelope` (fraction of the step).

    Returns
    -------
    dict
        ``{"scenario": "step", "cases": [...], "summary": {"worst_excursion", "passed", "cases_outside"}}``.
    """
    ok = excursion <= STEP_TOLERANCE
    return {"scenario": "step", "cases": [{"case": k, "worst_excursion": float(e), "inside": bool(o)}
                                          for k, (e, o) in enumerate(zip(excursion, ok))],
            "summary": {"worst_excursion": float(excursion.max()), "passed": bool(ok.all()),
                        "cases_outside": int((~ok).sum())}}


def distribution(values) -> dict:
    """Mean, worst (largest: every flight metric here is a cost) and :data:`PERCENTILES` of per-case values.

    Example
    -------
    >>> distribution([1.0, 2.0, 3.0, 4.0, 5.0])
    {'mean': 3.0, 'worst': 5.0, 'p5': 1.2, 'p50': 3.0, 'p95': 4.8}
    """
    v = np.asarray(values, dtype=float)
    out = {"mean": float(v.mean()), "worst": float(v.max())}
    out.update({f"p{q}": float(np.percentile(v, q)) for q in PERCENTILES})
    return out


def case_distributions(scenario: str, metrics: Mapping) -> dict:
    """The distribution (:func:`distribution`) of each per-case metric of a scenario's ``metrics``.

    ``step``: ``worst_excursion`` (of the step); ``disturbance``: ``peak_deg``, ``attenuation_s``;
    ``square``: ``<axis>_mse`` per axis (m^2, deg^2).
    """
    cases = metrics.get("cases") or []
    if scenario == "step":
        keys: Sequence[str] = ("worst_excursion",)
    elif scenario == "disturbance":
        keys = ("peak_deg", "attenuation_s")
    else:
        keys = tuple(f"{a}_mse" for a in ("x_m", "y_m", "z_m", "roll_deg", "pitch_deg"))
    return {k: distribution([c[k] for c in cases]) for k in keys if cases and k in cases[0]}
