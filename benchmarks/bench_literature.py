"""QFTbx's literature benchmark set: qft's automatic design against QFTbx's published designs.

The problems are the specs in ``benchmarks/literature/`` (one per QFTbx example, posed as
QFTbx poses it: see ``benchmarks/literature/README.md``); QFTbx's own design of each is in
``benchmarks/literature/qftbx_results.yaml``.

What "gain" means, on both sides
--------------------------------
QFTbx writes every controller in zero-pole-gain form, ``C(s) = k prod(s + z_i) / prod(s + p_j)``
with real zeros and poles, and reports ``k`` (README: "the gain of each is its high-frequency
gain"; for two zeros over one pole, "the coefficient of s at high frequency").  That ``k`` is
``lim_{s -> inf} s^r C(s)`` with ``r`` = poles - zeros, whatever the sign of ``r``.  qft writes
the same structure as ``gain * prod(s/z_i + 1) / prod(s/p_j + 1)`` and reports the same limit as
its realized high-frequency gain (:func:`qft.loop.high_frequency_gain`, ``info["hf_gain"]`` of
:func:`qft.autodesign.auto_design`).  So the ratio printed is ``qft k / QFTbx k`` for the same
structure; below 1 is a controller of less high-frequency gain.

Posings
-------
``design-frequencies``: ``auto_design(dense=False)``, the bounds at the design frequencies only
(QFTbx's posing of the plain problems).  ``dense``: ``auto_design(dense=True)``, qft's default.
Either way the designed controller is then checked by the full checker (dense grid, whole axis,
closed-loop stability of every plant): the ``dense`` column.  qft's search keeps its own margins
(0.2 dB on weights, 0.05 dB on the gain) in both posings: they cannot be switched off today.

Run::

    python benchmarks/bench_literature.py                    # every problem, both posings, 60 s each
    python benchmarks/bench_literature.py --budget 10 toolbox-2 dcm-k
    python benchmarks/bench_literature.py --published        # the oracle: QFTbx's designs checked by qft
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import yaml

HERE = Path(__file__).resolve().parent
LITERATURE = HERE / "literature"
RESULTS = LITERATURE / "qftbx_results.yaml"
POSINGS = ("design-frequencies", "dense")


class LiteratureProblem(NamedTuple):
    """One benchmark problem: ``(name, spec path, QFTbx gain k, QFTbx controller elements)``."""

    name: str
    spec: Path
    qftbx_gain: float
    qftbx_controller: list


def _results() -> dict:
    with open(RESULTS, encoding="utf-8") as f:
        return yaml.safe_load(f)["problems"]


def problems() -> list[LiteratureProblem]:
    """Every problem of the set, in the order of ``qftbx_results.yaml``.

    Returns
    -------
    list of LiteratureProblem
        ``(name, spec path, QFTbx's gain k, QFTbx's controller as qft elements)``; the elements
        are one-key mappings (``gain``, ``real_zero``, ``real_pole``) as a spec's ``controller:``.

    Example
    -------
    >>> ps = problems()
    >>> name, spec, k, elements = ps[1]
    >>> name, spec.name, round(k, 3), list(elements[1])
    ('toolbox-2', 'toolbox-2.yaml', 568.394, ['real_zero'])
    """
    out = []
    for name, entry in _results().items():
        out.append(LiteratureProblem(name, LITERATURE / f"{name}.yaml", float(entry["qftbx_gain"]),
                                     list(entry["controller"])))
    return out


def controller_text(elements) -> str:
    """Expression text of a list of ``gain`` / ``real_zero`` / ``real_pole`` elements (rad/s).

    Example
    -------
    >>> controller_text([{"gain": 2.0}, {"real_zero": 1.0}, {"real_pole": 10.0}])
    '2.0*(s/1.0 + 1)/(s/10.0 + 1)'
    """
    gain, num, den = 1.0, [], []
    for el in elements:
        (kind, value), = el.items()
        if kind == "gain":
            gain *= float(value)
        elif kind == "real_zero":
            num.append(f"(s/{float(value)!r} + 1)")
        elif kind == "real_pole":
            den.append(f"(s/{float(value)!r} + 1)")
        else:
            raise ValueError(f"element {kind!r}: QFTbx controllers are gain, real zeros and real poles")
    text = repr(float(gain)) + "".join("*" + z for z in num)
    if len(den) == 1:
        return text + "/" + den[0]
    return text + (("/(" + "*".join(den) + ")") if den else "")


def zpk_gain(elements) -> float:
    """QFTbx's ``k`` of a gain / real-zero / real-pole element list: ``gain * prod(p) / prod(z)``.

    Example
    -------
    >>> zpk_gain([{"gain": 2.0}, {"real_zero": 1.0}, {"real_pole": 10.0}])
    20.0
    """
    k = 1.0
    for el in elements:
        (kind, value), = el.items()
        k *= float(value) if kind in ("gain", "real_pole") else 1.0 / float(value)
    return k


def design_frequency_excess(problem, controller) -> list[dict]:
    """QFTbx's own measure at the design frequencies, recomputed on qft's plant grid (an oracle).

    For every spec and design frequency it applies at: the worst closed-loop value over the
    plants in dB minus the bound in dB (QFTbx's ``excess-db``; negative = met).  Tracking is
    the spread ``max_i |T_i| / min_i |T_i|`` against ``|TU| / |TL|``, as without a prefilter.
    Computed directly from the plant responses, not from qft's bounds.

    Parameters
    ----------
    problem : qft.spec.Problem
    controller : qft.expr.Expression

    Returns
    -------
    list of dict
        ``{"spec", "omega", "value_db", "bound_db", "excess_db"}``, design-frequency order.
    """
    omega = np.asarray(problem.frequencies, dtype=float)
    P = problem.plant.freqresp(omega)                    # (n_plants, n_freqs)
    C = np.asarray(controller.freqresp(omega))[None, :]
    L = C * P
    S = 1.0 / (1.0 + L)
    quantity = {"stability": np.abs(L * S), "output_disturbance": np.abs(S),
                "input_disturbance": np.abs(P * S), "control_effort": np.abs(C * S)}
    rows = []
    for spec in problem.specs:
        applies = spec.applies(omega)
        limit_db = 20 * np.log10(spec.limit(omega))
        for j, w in enumerate(omega):
            if not applies[j]:
                continue
            if spec.type == "tracking":
                t_db = 20 * np.log10(np.abs(L[:, j] * S[:, j]))
                value = float(t_db.max() - t_db.min())
            else:
                value = float(20 * np.log10(quantity[spec.type][:, j].max()))
            rows.append({"spec": spec.label, "omega": float(w), "value_db": value,
                         "bound_db": float(limit_db[j]), "excess_db": value - float(limit_db[j])})
    return rows


def check_published(name: str, points: int = 1000) -> dict:
    """QFTbx's published design of ``name`` checked by qft, at the design frequencies and densely.

    Returns
    -------
    dict
        ``design_passed`` (every spec's bounds at the design frequencies), ``design_margin_db``
        (qft's smallest design-frequency margin), ``excess_db`` and ``excess_at`` (the oracle's
        worst QFTbx-style excess, :func:`design_frequency_excess`), ``dense_passed`` /
        ``dense_margin_db`` / ``dense_omega`` / ``dense_spec`` (the worst dense-grid point),
        ``stable`` (every plant's closed loop), ``passed`` (qft's whole verdict), ``report``.
    """
    from qft.check import check_design
    from qft.spec import load

    entry = {p.name: p for p in problems()}[name]
    problem, design = load(entry.spec)
    design = design.with_filters(controller=controller_text(entry.qftbx_controller))
    report = check_design(problem, design, points=points)
    rows = design_frequency_excess(problem, design.require_controller())
    worst_row = max(rows, key=lambda r: r["excess_db"])
    # the worst point beyond the design frequencies: the dense grid, and the whole-axis certificate
    # (it sees a resonance past the dense grid's last decade, as maglev-upper's at 850 rad/s)
    points_ = [(s.worst.margin_db, s.worst.omega, s.label, "dense grid") for s in report.specs]
    points_ += [(s.whole_axis.margin_db, s.whole_axis.omega, s.label, "whole axis") for s in report.specs
                if s.whole_axis is not None and s.whole_axis.certified and math.isfinite(s.whole_axis.margin_db)]
    worst = min(points_, key=lambda t: t[0])
    return {"name": name, "passed": report.passed,
            "design_passed": all(s.bounds_passed for s in report.specs),
            "design_margin_db": report.smallest_design_margin_db,
            "excess_db": worst_row["excess_db"], "excess_at": (worst_row["spec"], worst_row["omega"]),
            "dense_passed": all(s.dense_passed and s.whole_axis_passed for s in report.specs),
            "dense_margin_db": worst[0], "dense_omega": worst[1], "dense_spec": worst[2], "dense_where": worst[3],
            "stable": report.stability.passed,
            "unstable_plants": len(report.stability.unstable_plants),
            "n_plants": report.stability.n_plants, "hf_gain": report.hf_gain, "report": report}


def run_auto(entry: LiteratureProblem, posing: str, budget_s: float, seed: int = 0) -> dict:
    """One automatic design of ``entry`` in ``posing``, then the full check of what it designed."""
    from qft.autodesign import auto_design
    from qft.check import check_design
    from qft.spec import load

    problem, design = load(entry.spec)
    t0 = time.perf_counter()
    try:
        ad = auto_design(problem, design, time_budget_s=budget_s, seed=seed, dense=(posing == "dense"))
    except Exception as exc:                      # a search that finds nothing is a result here
        return {"gain": None, "dense_passed": None, "time_s": time.perf_counter() - t0,
                "note": f"{type(exc).__name__}: {str(exc).splitlines()[0][:90]}"}
    t_search = time.perf_counter() - t0
    report = check_design(problem, ad.design)
    return {"gain": float(ad.info["hf_gain"]), "dense_passed": report.passed, "time_s": t_search,
            "note": "", "controller": ad.info["controller"]}


def _fmt(x, spec=".6g"):
    return "-" if x is None else format(x, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="problems to run (default: all)")
    ap.add_argument("--budget", type=float, default=60.0, help="time_budget_s of auto_design (s)")
    ap.add_argument("--posing", choices=POSINGS + ("both",), default="both")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--published", action="store_true", help="check QFTbx's designs instead")
    args = ap.parse_args(argv)
    selected = [p for p in problems() if not args.names or p.name in args.names]
    if args.published:
        print("| problem | QFTbx k | design freqs | qft margin dB | QFTbx-style excess dB (at) | dense | "
              "worst dense margin dB (spec, rad/s) | unstable plants |")
        print("|---|---|---|---|---|---|---|---|")
        for p in selected:
            r = check_published(p.name)
            print(f"| {p.name} | {p.qftbx_gain:.6g} | {'PASS' if r['design_passed'] else 'FAIL'} | "
                  f"{r['design_margin_db']:+.3e} | {r['excess_db']:+.3e} ({r['excess_at'][0]}, {r['excess_at'][1]:g}) | "
                  f"{'PASS' if r['dense_passed'] else 'FAIL'} | {r['dense_margin_db']:+.3f} ({r['dense_spec']}, "
                  f"{r['dense_omega']:.4g}, {r['dense_where']}) | {r['unstable_plants']}/{r['n_plants']} |", flush=True)
        return 0
    posings = POSINGS if args.posing == "both" else (args.posing,)
    print("| problem | posing | QFTbx gain | qft gain | ratio | dense | time s | note |")
    print("|---|---|---|---|---|---|---|---|")
    for p in selected:
        for posing in posings:
            r = run_auto(p, posing, args.budget, args.seed)
            ratio = None if r["gain"] is None else r["gain"] / p.qftbx_gain
            dense = "-" if r["dense_passed"] is None else ("PASS" if r["dense_passed"] else "FAIL")
            print(f"| {p.name} | {posing} | {p.qftbx_gain:.6g} | {_fmt(r['gain'])} | {_fmt(ratio, '.3f')} | "
                  f"{dense} | {r['time_s']:.1f} | {r['note']} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
