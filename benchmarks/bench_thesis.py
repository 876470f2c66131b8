"""The thesis comparison, fairly (issue 12, part 6): tune both position controllers the same way, fly the family.

Run from the repository root:  python benchmarks/bench_thesis.py [--seed S] [--popsize P] [--generations G]
                                                                 [--budget SECONDS] [--out docs/thesis_comparison.md]
                                                                 [--quick]

1. Tune, on the nominal vehicle in the square flight of ``specs/quadrotor.yaml``, with the same
   optimizer (scipy's differential evolution), seed and number of simulated flights
   (:func:`qft.flight.tune.tune_position`):
   - the fuzzy position controller's scalings (Table 3 kept) under the QFT attitude loop;
   - the ArduCopter-style cascade's gains under the QFT attitude loop (the same attitude loop:
     the position controllers compared alone);
   - the ArduCopter-style cascade's gains under ArduCopter's attitude loop (Table 5's "ArduCopter":
     ArduCopter's attitude and position controllers).
2. Fly the 36-case family (the parameter grid) on the square with each tuned controller and, as
   reference, the untuned ones (every case its own flight), and print the MSE (eq. 22a) for x, y, z,
   roll and pitch next to the thesis's Tables 4 and 5 (means over its five experiments).
3. Write the table, the objective, the optimizer settings, the seed, the flight counts, the time
   taken and the conclusion to ``--out`` (``docs/thesis_comparison.md``; ``--quick`` writes nowhere
   unless ``--out`` is given).

``--quick``: a smoke run (2 x 3 vectors per generation, 1 generation, a 2 x 2 family, 12 s of flight).
"""

import argparse
import copy
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from qft.flight import load_flight_spec  # noqa: E402
from qft.flight.run import _exported_filters  # noqa: E402
from qft.flight.tune import OBJECTIVE, SPACES, TuneSettings, fly_family, tune_position  # noqa: E402

#: Thesis Table 5 (five experiments, m^2): QFT-Fuzzy and ArduCopter, X and Y directions.
TABLE5 = {"qft-fuzzy": {"x_m": (0.64, 1.11, 0.85, 0.80, 0.84), "y_m": (0.74, 1.01, 0.90, 0.91, 0.77)},
          "arducopter": {"x_m": (1.53, 1.57, 1.51, 1.81, 1.38), "y_m": (1.76, 1.59, 1.75, 1.77, 2.05)}}
#: Thesis Table 4 (five experiments, deg^2): QFT and ArduCopter attitude, both under ArduCopter's position loop.
TABLE4 = {"qft": {"roll_deg": (0.4201, 0.5580, 0.5022, 0.6360, 0.7976),
                  "pitch_deg": (0.5279, 0.4971, 0.5206, 0.7193, 0.6391)},
          "arducopter": {"roll_deg": (2.1948, 3.2373, 2.5675, 3.0890, 2.0586),
                         "pitch_deg": (2.7924, 3.8660, 3.8743, 2.7414, 2.0365)}}
AXES = ("x_m", "y_m", "z_m", "roll_deg", "pitch_deg")


def _mean(v):
    return sum(v) / len(v)


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "load average " + ", ".join(f"{v:.2f}" for v in os.getloadavg())


def _thesis(label: str) -> dict:
    """The thesis's mean per axis for the configuration a row stands for (empty where it reports none)."""
    if label.startswith("qft + fuzzy"):
        return {k: _mean(v) for k, v in TABLE5["qft-fuzzy"].items()}
    if label.startswith("ardupilot + ardupilot"):
        out = {k: _mean(v) for k, v in TABLE5["arducopter"].items()}
        out.update({k: _mean(v) for k, v in TABLE4["arducopter"].items()})
        return out
    if label.startswith("qft + ardupilot"):
        return {k: _mean(v) for k, v in TABLE4["qft"].items()}
    return {}


def _at_bounds(r) -> str:
    """The tuned parameters within 5 % of the log-scale range from a bound of the search space."""
    import math

    near = []
    for (name, lo, hi), v in zip(SPACES[r.position], r.best):
        u = (math.log10(v) - math.log10(lo)) / (math.log10(hi) - math.log10(lo))
        if u < 0.05 or u > 0.95:
            near.append(f"{name} ({'lower' if u < 0.05 else 'upper'})")
    return ", ".join(near) or "none"


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--popsize", type=int, default=8, help="DE population multiplier (x 3 parameters)")
    ap.add_argument("--generations", type=int, default=9, help="DE generations after the initial population")
    ap.add_argument("--budget", type=float, default=900.0, help="time budget of each tuning (s)")
    ap.add_argument("--out", default=None, help="markdown report (default docs/thesis_comparison.md)")
    ap.add_argument("--quick", action="store_true", help="a smoke run (tiny population, short flight)")
    args = ap.parse_args(argv)
    flight = load_flight_spec(os.path.join(ROOT, "specs", "quadrotor.yaml"))
    _, export = _exported_filters(flight["_design_path"], 400.0, "tustin")
    settings = TuneSettings(popsize=args.popsize, generations=args.generations, seed=args.seed, budget_s=args.budget)
    out = args.out if args.out or args.quick else os.path.join(ROOT, "docs", "thesis_comparison.md")
    if args.quick:
        flight = copy.deepcopy(flight)
        flight["scenarios"]["square"]["duration_s"] = 12.0
        flight["family"] = {"inertia_points": 2, "km_points": 2, "spread": 0.25}
        settings = TuneSettings(popsize=2, generations=1, seed=args.seed, budget_s=args.budget)
    start_up = _uptime()
    print(f"uptime at start: {start_up}")
    print(f"objective: {OBJECTIVE}")
    print(f"optimizer: {settings.to_dict()}")
    t_all = time.perf_counter()
    tunings = {}
    for key, position, attitude in (("fuzzy/qft", "fuzzy", "qft"), ("ardupilot/qft", "ardupilot", "qft"),
                                    ("ardupilot/ardupilot", "ardupilot", "ardupilot")):
        def report(p, key=key):
            print(f"  {key}: generation {p.generation}, {p.flights} flights, best {p.best_objective:.5g} m^2, "
                  f"{p.elapsed_s:.1f} s", flush=True)
        print(f"\ntuning the {position} position controller under the {attitude} attitude loop")
        r = tune_position(flight, export, position, settings, attitude=attitude, progress=report)
        tunings[key] = r
        print(f"  start {dict(zip(r.names, r.start))}: {r.start_objective:.5g} m^2 -> best "
              f"{ {k: round(v, 4) for k, v in r.parameters.items()} }: {r.best_objective:.5g} m^2 "
              f"({r.flights} flights, {r.elapsed_s:.1f} s{', budget exhausted' if r.budget_exhausted else ''}; "
              f"uptime {_uptime()})")
    counts = {k: r.flights for k, r in tunings.items()}
    same = len(set(counts.values())) == 1
    print(f"\nflights per tuning: {counts} ({'the same' if same else 'NOT the same'})")
    configs = [("qft + fuzzy (spec's scalings)", "qft", "fuzzy", None),
               ("qft + fuzzy (tuned)", "qft", "fuzzy", tunings["fuzzy/qft"].best),
               ("qft + ardupilot position (spec's gains)", "qft", "ardupilot", None),
               ("qft + ardupilot position (tuned)", "qft", "ardupilot", tunings["ardupilot/qft"].best),
               ("ardupilot + ardupilot (spec's gains)", "ardupilot", "ardupilot", None),
               ("ardupilot + ardupilot (position tuned)", "ardupilot", "ardupilot",
                tunings["ardupilot/ardupilot"].best)]
    t_fam = time.perf_counter()
    rows = fly_family(flight, export, configs)
    fam_s = time.perf_counter() - t_fam
    total_s = time.perf_counter() - t_all
    n_cases = rows[0].cases
    print(f"\nthe {n_cases}-case family on the square, every case its own flight ({fam_s:.1f} s)")
    header = ("configuration", "x MSE (m^2)", "y MSE (m^2)", "z MSE (m^2)", "roll MSE (deg^2)", "pitch MSE (deg^2)",
              "left the square")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        cells = [f"{_fmt(r.mse_mean[a])} ({_fmt(r.mse_worst[a])})" for a in AXES]
        lines.append(f"| {r.label} | " + " | ".join(cells) + f" | {r.diverged} of {r.cases} |")
        th = _thesis(r.label)
        if th and "tuned" in r.label:
            which = "Tables 4 and 5" if "x_m" in th and "roll_deg" in th else "Table 5" if "x_m" in th else "Table 4"
            lines.append(f"| thesis, {which} (mean of 5 experiments) | "
                         + " | ".join(_fmt(th[a]) if a in th else "-" for a in AXES) + " | |")
    table = "\n".join(lines)
    stayed = [f"| {r.label} | " + " | ".join(_fmt(r.stayed_mean(a)) for a in AXES) + f" | {r.cases - r.diverged} |"
              for r in rows if r.diverged]
    if stayed:
        table += ("\n\nThe configurations with cases that left the square, averaged over the cases that stayed:\n\n"
                  "| configuration | x | y | z | roll | pitch | cases |\n|---|---|---|---|---|---|---|\n"
                  + "\n".join(stayed))
    print(table)

    def xy(r, stayed=False):
        if stayed:
            return 0.5 * (r.stayed_mean("x_m") + r.stayed_mean("y_m"))
        return 0.5 * (r.mse_mean["x_m"] + r.mse_mean["y_m"])

    def att(r, stayed=False):
        if stayed:
            return r.stayed_mean("roll_deg") + r.stayed_mean("pitch_deg")
        return r.mse_mean["roll_deg"] + r.mse_mean["pitch_deg"]
    by = {r.label: r for r in rows}
    fz, cq, ca = (by["qft + fuzzy (tuned)"], by["qft + ardupilot position (tuned)"],
                  by["ardupilot + ardupilot (position tuned)"])
    th_fz = _mean(TABLE5["qft-fuzzy"]["x_m"] + TABLE5["qft-fuzzy"]["y_m"])
    th_ac = _mean(TABLE5["arducopter"]["x_m"] + TABLE5["arducopter"]["y_m"])
    jf, jq, ja = (tunings[k].best_objective for k in ("fuzzy/qft", "ardupilot/qft", "ardupilot/ardupilot"))
    # the verdict: fuzzy better than the baseline on the objective both were tuned for AND on the family's
    # cases that the baseline keeps on the square (a case that leaves the square is counted apart)
    better_nominal = jf < jq and jf < ja
    better_family = xy(fz, True) < xy(cq, True) and xy(fz, True) < xy(ca, True)
    if better_nominal and better_family:
        verdict5 = "reproduces"
    elif not better_nominal and not better_family:
        verdict5 = "does NOT reproduce"
    else:
        verdict5 = "reproduces only in part"
    pq, pa = by["qft + ardupilot position (spec's gains)"], by["ardupilot + ardupilot (spec's gains)"]
    f0 = by["qft + fuzzy (spec's scalings)"]
    th_att = (_mean(TABLE4["qft"]["roll_deg"] + TABLE4["qft"]["pitch_deg"])
              / _mean(TABLE4["arducopter"]["roll_deg"] + TABLE4["arducopter"]["pitch_deg"]))
    concl = [
        f"- **Position (Table 5)**: the thesis reports QFT-Fuzzy / ArduCopter = {th_fz:.4g} / {th_ac:.4g} m^2 "
        f"(ratio {th_fz / th_ac:.3f}). On the objective both were tuned for (nominal vehicle) the tuned fuzzy "
        f"controller scores {jf:.4g} m^2, the tuned cascade {jq:.4g} m^2 under the same QFT attitude loop "
        f"(ratio fuzzy / cascade {jf / jq:.3f}) and {ja:.4g} m^2 under ArduCopter's attitude loop "
        f"(ratio {jf / ja:.3f}). On the {n_cases}-case family the tuned fuzzy controller keeps "
        f"{fz.cases - fz.diverged} of {fz.cases} cases on the square with a mean X/Y MSE of {xy(fz):.4g} m^2; "
        f"the tuned cascade keeps {cq.cases - cq.diverged} under the QFT attitude loop ({xy(cq, True):.4g} m^2 over "
        f"those; ratio of the means over the kept cases {xy(fz, True) / xy(cq, True):.3f}) and "
        f"{ca.cases - ca.diverged} under ArduCopter's ({xy(ca, True):.4g} m^2 over those, ratio "
        f"{xy(fz, True) / xy(ca, True):.3f}). The thesis's improvement (fuzzy tracks better than the baseline) "
        f"**{verdict5}**: " + ("the fuzzy controller tracks better." if verdict5 == "reproduces" else
                               "tuned the same way, the ArduCopter-style cascade tracks the square better"
                               + ("" if not better_nominal else " on the family")
                               + f"; cases that left the square: fuzzy {fz.diverged}, cascades {cq.diverged} (QFT "
                               f"attitude) and {ca.diverged} (ArduCopter attitude) of {n_cases}; every gain was "
                               "tuned on the nominal vehicle only."),
        f"- **Attitude (Table 4**, QFT vs ArduCopter attitude under the same, spec's, ArduCopter-style position "
        f"gains): roll + pitch MSE {att(pq):.4g} deg^2 for QFT against {att(pa, True):.4g} deg^2 for ArduCopter over "
        f"the {pa.cases - pa.diverged} cases it keeps on the square ({pa.diverged} left), ratio "
        f"{att(pq) / att(pa, True):.3f}; the thesis reports {th_att:.3f} (QFT 80 % better): "
        + ("reproduced." if att(pq) / att(pa, True) < 1 else "not reproduced on the cases ArduCopter keeps"
           + (f"; the QFT loop keeps {pq.cases - pq.diverged} of {pq.cases} cases on the square."
              if pq.diverged < pa.diverged else ".")),
        f"- Attitude tracking under the tuned fuzzy controller (roll / pitch MSE {fz.mse_mean['roll_deg']:.4g} / "
        f"{fz.mse_mean['pitch_deg']:.4g} deg^2 against {f0.mse_mean['roll_deg']:.4g} / {f0.mse_mean['pitch_deg']:.4g} "
        "with the spec's scalings): the objective, like Table 5, weighs position only, so the tuner is free to make "
        "the lean commands as busy as the position error rewards."]
    print("\n" + "\n".join(concl))
    print(f"\ntotal {total_s:.1f} s; uptime at the end: {_uptime()}")
    if out:
        spaces = "\n".join(f"  - `{pos}`: " + ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, lo, hi in sp)
                           for pos, sp in SPACES.items())
        tune_lines = "\n".join(
            f"| {k} | {dict(zip(r.names, r.start))} | {r.start_objective:.4g} | "
            f"{ {n: round(v, 4) for n, v in r.parameters.items()} } | {r.best_objective:.4g} | {r.flights} | "
            f"{r.generations} | {r.elapsed_s:.1f} | {'yes' if r.budget_exhausted else 'no'} | {_at_bounds(r)} |"
            for k, r in tunings.items())
        text = f"""# The thesis comparison, fairly (issue 12, part 6)

Generated by `python benchmarks/bench_thesis.py{' --quick' if args.quick else ''}` (seed {args.seed});
every number below comes from that run. Machine: 2 cores shared with other work; `uptime` at the start:
`{start_up}`; at the end: `{_uptime()}`.

## What was tuned, and how

- **Objective** (the same for every controller): {OBJECTIVE}; a flight that leaves the square scores
  1e6. The square is `specs/quadrotor.yaml`'s (`scenarios.square`, {flight['scenarios']['square'].get('duration_s', 45)} s).
- **Fuzzy position controller**: Table 3's rules, the triangle membership functions, min inference and
  centre of area kept; tuned: the X/Y controllers' (identical, as in the thesis) input scalings (error and
  rate steps) and output scaling (output step; the output saturates at two steps). Z kept as in the spec.
- **ArduCopter-style baseline**: horizontal position P, velocity P and lean-angle limit; altitude gains kept.
- Search space (log scale):
{spaces}
- **Optimizer**: `{settings.to_dict()}`; each generation (a population) is one batched run of the
  simulator, every vector its own flight on the nominal vehicle. The flight spec's values start the search
  (they replace one member of the initial population), so no tuned controller is worse than its start on
  the objective.
- Flights per tuning: {counts} ({'the same for every controller' if same else 'NOT the same'}).

| tuning (position / attitude) | start | objective (m^2) | tuned | objective (m^2) | flights | generations | time (s) | budget hit | near a bound (within 5 % on the log scale) |
|---|---|---|---|---|---|---|---|---|---|
{tune_lines}

## The {n_cases}-case family on the square

Every case flies its own square (its set point waits at the slow corners for that case only). Mean over
the cases (worst case in brackets); positions m^2, angles deg^2 (eq. 22a). The thesis rows are the means
of its five *experiments* (Tables 4 and 5; it reports no Z and, in Table 5, no attitude); ours are
simulations of the family, so only ratios compare. A case has left the square when its X, Y or Z
MSE exceeds 100 m^2 (a case that falls away has left it too). ArduCopter's attitude loop flies with
ArduCopter's mixer (attitude before throttle) and its rate integrators clamped at IMAX and frozen
while the mixer limits, and its input shaping and angle P as square-root laws with the
acceleration limit ATC_ACCEL_x_MAX (`qft/flight/mixer.py`, `qft.stack.firmware.Shaping`,
`docs/flight_stacks.md` §5): under saturation it gives up thrust, not attitude, so cases it loses
fall away. Not modelled: the Euler-axis conversion of the acceleration limits, and any limit of the
position cascade's climb rate or acceleration. The QFT attitude loop flies the vehicle's mixing
matrix with each motor clamped (the thesis's model).

{table}

Time: tunings and family {total_s:.1f} s in all (the family {fam_s:.1f} s).

## Conclusion

{chr(10).join(concl)}
"""
        os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
        tmp = out + ".tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, out)
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
