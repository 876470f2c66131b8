"""Flight spec (``specs/quadrotor.yaml``) and scenario runs with their metrics.

The spec names a QFT design spec; its controller and prefilter are exported
(:func:`qft.export.run_export`) and the *exported discrete* filters fly the
nonlinear vehicle (:mod:`qft.simulate`).
"""

from __future__ import annotations

import math
import os

import numpy as np
import yaml

from .errors import SpecError
from .fuzzy import FuzzyPD
from .simulate import (SCENARIOS, _attitude_cascade, _attitude_qft, cascade_position, disturbance_scenario,
                       error_average_deviation, family, fuzzy_position, mse, run_scenario, square_scenario,
                       step_scenario, wind_force)

__all__ = ["load_flight_spec", "fly", "SCENARIOS"]

_TOP = {"qft_flight", "name", "design", "export", "vehicle", "family", "fuzzy", "baseline", "scenarios"}
_VEHICLE = {"mass_kg", "arm_length_m", "kT", "kQ", "Ixx", "Iyy", "Izz", "km", "max_motor_speed_rad_s", "frame"}


def _need(d, keys, path, problems):
    for k in keys:
        if k not in d:
            problems.append(f"{path}.{k}: missing")


def _unknown(d, keys, path, problems):
    for k in d:
        if k not in keys:
            problems.append(f"{path}.{k}: unknown key; valid keys: {', '.join(sorted(keys))}")


def load_flight_spec(path):
    """Read and validate a flight spec; every problem is reported with its key path."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
    except OSError as exc:
        raise SpecError(f"{path}: cannot read spec file: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise SpecError(f"{path}: not valid YAML: {exc}") from None
    problems = []
    if not isinstance(data, dict):
        raise SpecError(f"{path}: expected a mapping")
    _unknown(data, _TOP, "", problems)
    if data.get("qft_flight") != 1:
        problems.append(f"qft_flight: expected flight spec version 1, got {data.get('qft_flight')!r}")
    _need(data, ("design", "vehicle", "fuzzy", "scenarios"), "", problems)
    v = data.get("vehicle", {})
    if isinstance(v, dict):
        _unknown(v, _VEHICLE, "vehicle", problems)
        _need(v, _VEHICLE - {"frame"}, "vehicle", problems)
        for k, val in v.items():
            if k != "frame" and (isinstance(val, bool) or not isinstance(val, (int, float)) or val <= 0):
                problems.append(f"vehicle.{k}: expected a number > 0, got {val!r}")
    fz = data.get("fuzzy", {})
    if isinstance(fz, dict):
        _unknown(fz, {"x", "y", "z"}, "fuzzy", problems)
        _need(fz, ("x", "y", "z"), "fuzzy", problems)
    sc = data.get("scenarios", {})
    if isinstance(sc, dict):
        _unknown(sc, set(SCENARIOS) | {"wind"}, "scenarios", problems)
    design = data.get("design")
    if isinstance(design, str):
        design = os.path.join(os.path.dirname(os.path.abspath(path)), design)
        if not os.path.exists(design):
            problems.append(f"design: no such spec file {data['design']!r}")
    if problems:
        raise SpecError(problems)
    data["_design_path"] = design
    return data


def _fuzzy(d, out_key):
    return FuzzyPD(float(d["error_step_m"]), float(d["rate_step_m_s"]), float(d[out_key]))


def _controllers(flight, n, export_data, attitude, position):
    v = flight["vehicle"]
    if attitude == "qft":
        att = _attitude_qft(export_data, n)
    else:
        b = flight["baseline"]["attitude"]
        tmax = v["kT"] * v["max_motor_speed_rad_s"] ** 2
        tau = (math.sqrt(2) if v.get("frame", "plus") == "x" else 1.0) * tmax * v["arm_length_m"]
        att = _attitude_cascade({"Ka": b["ATC_ANG_PIT_P"], "Kp": b["ATC_RAT_PIT_P"] * tau,
                                 "Ki": b["ATC_RAT_PIT_I"] * tau, "Kd": b["ATC_RAT_PIT_D"] * tau,
                                 "d_filter_hz": b["ATC_RAT_PIT_FLTD"]}, 1 / 400, n)
    f = flight["fuzzy"]
    if position == "fuzzy":
        pos = fuzzy_position(_fuzzy(f["x"], "output_step_deg"), _fuzzy(f["y"], "output_step_deg"),
                             _fuzzy(f["z"], "output_step_n"), v["mass_kg"])
    else:
        pos = cascade_position(v["mass_kg"], **flight["baseline"]["position"])
    return att, pos


def fly(flight, scenario, export_data, attitude="qft", position="fuzzy", progress=None):
    """Run ``scenario`` for the whole family; returns ``(history, metrics)``."""
    if scenario not in SCENARIOS:
        raise SpecError(f"--scenario: expected one of {', '.join(SCENARIOS)}, got {scenario!r}")
    fam = flight.get("family", {})
    veh, cases = family(flight["vehicle"], fam.get("inertia_points", 6), fam.get("km_points", 6),
                        fam.get("spread", 0.25))
    cfg = flight["scenarios"].get(scenario, {})
    if scenario == "step":
        amps = cfg.get("amplitudes_deg", [5, 15, 25])
        # every amplitude for every case, flown at once
        import dataclasses

        veh = dataclasses.replace(veh, **{k: np.tile(getattr(veh, k), (len(amps),) + (1,) * (getattr(veh, k).ndim - 1))
                                          for k in ("m", "l", "kT", "kQ", "I", "km")})
        cases = [dict(c, amplitude_deg=a) for a in amps for c in cases]
        sc = step_scenario(np.radians(np.repeat(amps, len(cases) // len(amps))), cfg.get("t_step_s", 0.5),
                           cfg.get("duration_s", 3.5))
    elif scenario == "disturbance":
        sc = disturbance_scenario(cfg.get("duration_s", 6.0), cfg.get("altitude_m", 5.0), cfg.get("release_s", 2.0))
    else:
        side = cfg.get("side_m", 10.0)
        h = side / 2
        wps = [(h, 0, False), (side, 0, True), (side, h, False), (side, side, True),
               (h, side, False), (0, side, True), (0, h, False), (0, 0, True)]
        sc = square_scenario(wps, cfg.get("speed_m_s", 2.5), cfg.get("reach_m", 0.3), cfg.get("altitude_m", 5.0),
                             cfg.get("duration_s", 45.0))
    w = flight["scenarios"].get("wind")
    if w and scenario in w.get("applies_to", ["square"]):
        sc["wind"] = wind_force(w.get("constant_n", (0, 0, 0)), w.get("gust_n", (0, 0, 0)),
                                w.get("gust_start_s", 10.0), w.get("gust_duration_s", 3.0))
    att, pos = _controllers(flight, veh.n, export_data, attitude, position)
    hist = run_scenario(scenario, veh, att, pos, sc, progress)
    return hist, _metrics(scenario, hist, cases, sc)


def _metrics(scenario, h, cases, sc):
    out = {"scenario": scenario, "cases": []}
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
        hang = after & (t <= sc["t_release"] + 1.0)
        peak = np.abs(th[:, hang]).max(axis=1)
        times = []
        for k in range(th.shape[0]):
            above = np.flatnonzero(np.abs(th[k, hang]) > 0.1 * peak[k])
            times.append(float(t[hang][above[-1]] - sc["t_release"]) if above.size else 0.0)
        for c, p, a in zip(cases, peak, times):
            out["cases"].append({**c, "peak_deg": float(p), "attenuation_s": a})
        out["summary"] = {"peak_deg_max": float(peak.max()), "attenuation_s_max": float(max(times)),
                          "attenuation_definition": "time after release until |pitch| stays below 10 % of its "
                                                    "peak while the mass hangs"}
        return out
    rows = {}
    for axis, d, a, scale in (("x_m", "xd", "x", 1.0), ("y_m", "yd", "y", 1.0), ("z_m", "zd", "z", 1.0),
                              ("roll_deg", "roll_d", "roll", 180 / math.pi), ("pitch_deg", "pitch_d", "pitch", 180 / math.pi)):
        m = mse(h[d] * scale, h[a] * scale)
        e = error_average_deviation(h[d] * scale, h[a] * scale)
        rows[axis] = {"mse_mean": float(m.mean()), "mse_max": float(m.max()), "avg_dev_mean": float(e.mean())}
        for c, mm, ee in zip(cases, m, e):
            c.setdefault("_m", {})[axis] = (float(mm), float(ee))
    for c in cases:
        vals = c.pop("_m")
        out["cases"].append({**c, **{f"{k}_mse": v[0] for k, v in vals.items()},
                             **{f"{k}_avg_dev": v[1] for k, v in vals.items()}})
    out["summary"] = rows
    return out


def step_envelope(metrics, design_problem):
    """Worst excursion of the normalized step responses outside the TL/TU step envelope."""
    import control

    spec = next(s for s in design_problem.specs if s.type == "tracking")
    t = metrics["_t"]
    keep = t >= 0
    tt = t[keep]
    lo = control.step_response(control.tf(spec.lower.rational().num, spec.lower.rational().den), tt).outputs
    up = control.step_response(control.tf(spec.upper.rational().num, spec.upper.rational().den), tt).outputs
    y = metrics["_y"][:, keep]
    excursion = np.maximum(y - up, lo - y).max(axis=1)
    return tt, y, lo, up, excursion
