"""``qft`` command line: parse options, call the library, format output.

Exit codes: 0 success (or a design that passes), 1 a design that fails its
specs, 2 bad input or usage.  Heavy modules are imported inside commands so
that ``qft --help`` starts fast.
"""

from __future__ import annotations

import functools
import os
import sys
import time

import click

EXIT_FAIL = 1
EXIT_BAD_INPUT = 2


def _handle_errors(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from qft.errors import QFTError

        try:
            return fn(*args, **kwargs)
        except QFTError as exc:
            problems = getattr(exc, "problems", None) or [str(exc)]
            click.echo(f"error: {len(problems)} problem(s) in the input:" if len(problems) > 1 else
                       f"error: {problems[0]}", err=True)
            if len(problems) > 1:
                for p in problems:
                    click.echo(f"  - {p}", err=True)
            sys.exit(EXIT_BAD_INPUT)
    return wrapper


def _load(spec_path, controller=None, prefilter=None):
    from qft.spec import load_spec, override

    problem = load_spec(spec_path)
    return override(problem, controller=controller, prefilter=prefilter)


def _phase_step(value):
    from qft.bounds import phase_grid
    from qft.errors import SpecError

    try:
        phase_grid(value)
    except SpecError as exc:
        raise SpecError(f"--phase-step: {exc}") from None
    return value


def _save(ax, out, name, svg):
    from qft.io import save_figure

    paths = [os.path.join(out, f"{name}.png")]
    save_figure(ax.figure, paths[0])
    if svg:
        paths.append(os.path.join(out, f"{name}.svg"))
        save_figure(ax.figure, paths[1])
    return paths


def _save_charts(problem, bounds, out, svg):
    """nichols.png (all specs) and nichols_<spec>.png (one per spec)."""
    from qft.plotting import plot_nichols

    paths = _save(plot_nichols(problem, bounds), out, "nichols", svg)
    for label in bounds.labels[:-1]:
        name = "nichols_" + label.replace("#", "_")
        paths += _save(plot_nichols(problem, bounds, label=label), out, name, svg)
    return paths


spec_argument = click.argument("spec", type=click.Path(dir_okay=False))
out_option = click.option("--out", "out", type=click.Path(file_okay=False), required=True,
                          help="Output folder (created if missing).")
phase_option = click.option("--phase-step", "phase_step", type=float, default=1.0, show_default=True,
                            help="Phase grid of the bounds in degrees (must divide 360).")
svg_option = click.option("--svg", is_flag=True, help="Also write SVG charts.")
controller_option = click.option("--controller", default=None, metavar="EXPR",
                                 help="Controller C(s), overriding the spec's.")
prefilter_option = click.option("--prefilter", default=None, metavar="EXPR",
                                help="Prefilter F(s), overriding the spec's.")
points_option = click.option("--points", type=click.IntRange(min=10), default=1000, show_default=True,
                             help="Dense-grid points of the closed-loop check (before refinement).")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option("0.1.0", prog_name="qft")
def cli():
    """Quantitative Feedback Theory robust control design.

    A spec file (YAML) describes an uncertain plant, design frequencies and
    performance specs; qft computes templates, exact bounds on the Nichols
    chart, and checks a controller and prefilter against them.
    """


@cli.command()
@spec_argument
@out_option
@svg_option
@_handle_errors
def templates(spec, out, svg):
    """Plant templates at the design frequencies: templates.csv, templates.png."""
    from qft.io import write_templates_csv
    from qft.plotting import plot_templates
    from qft.templates import compute_templates

    problem = _load(spec)
    tpl = compute_templates(problem)
    write_templates_csv(os.path.join(out, "templates.csv"), tpl)
    paths = _save(plot_templates(tpl), out, "templates", svg)
    click.echo(f"{tpl.values.shape[0]} plants x {tpl.omega.size} frequencies -> "
               f"{os.path.join(out, 'templates.csv')}, {', '.join(paths)}")


def _bounds_summary(problem, bounds):
    from qft.spec import implied_margins

    lines = []
    for s in problem.specs:
        if s.type == "stability" and not s.weight.names - {"s"} and "s" not in s.weight.names:
            gm, pm = implied_margins(float(abs(s.weight.freqresp(1.0))))
            lines.append(f"{s.label}: W = {float(abs(s.weight.freqresp(1.0))):g} implies gain margin >= "
                         f"{gm:.2f} dB and phase margin >= {pm:.2f} deg")
    bad = bounds.infeasible("all")
    if bad:
        by_w = {}
        for w, ph in bad:
            by_w.setdefault(w, []).append(ph)
        for w, phs in by_w.items():
            lines.append(f"no |L0| allowed at omega = {w:g} rad/s for {len(phs)} phase(s) "
                         f"(from {min(phs):g} to {max(phs):g} deg)")
    return lines


@cli.command()
@spec_argument
@out_option
@phase_option
@svg_option
@_handle_errors
def bounds(spec, out, phase_step, svg):
    """Exact bounds of every spec and their intersection: bounds.csv, nichols.png."""
    from qft.bounds import compute_bounds
    from qft.io import write_bounds_csv

    _phase_step(phase_step)
    problem = _load(spec)
    b = compute_bounds(problem, phase_step_deg=phase_step)
    write_bounds_csv(os.path.join(out, "bounds.csv"), b)
    paths = _save_charts(problem, b, out, svg)
    for line in _bounds_summary(problem, b):
        click.echo(line)
    click.echo(f"{len(b.lo_db)} forbidden intervals -> {os.path.join(out, 'bounds.csv')}, {', '.join(paths)}")


@cli.command()
@spec_argument
@controller_option
@prefilter_option
@click.option("--json", "json_path", type=click.Path(dir_okay=False), default=None,
              help="Also write the report as JSON to this file.")
@points_option
@click.option("--time", "time_dir", type=click.Path(file_okay=False), default=None, metavar="DIR",
              help="Also validate in the time domain: step responses of F T of every plant against the TL/TU "
                   "steps, and the disturbance step response (PNG and JSON into DIR); a response outside the "
                   "envelope fails the check.")
@_handle_errors
def check(spec, controller, prefilter, json_path, points, time_dir):
    """Check a controller (and prefilter): exit 0 if every spec holds, 1 if not."""
    from qft.check import check_problem, cost_text
    from qft.io import write_json

    problem = _load(spec, controller, prefilter)
    report, cost = check_problem(problem, points=points)
    click.echo(report.to_text())
    data = report.to_dict()
    passed = report.passed
    if time_dir is not None:
        td = _time_validation(problem, time_dir)
        data["time"] = td
        passed = passed and td["passed"]
    if cost is not None:
        click.echo("\n".join(cost_text(cost)))
        data["realization"] = cost
    if json_path:
        write_json(json_path, data)
    sys.exit(0 if passed else EXIT_FAIL)


def _time_validation(problem, out):
    """Run the time-domain validation, write its PNGs and JSON, print a line; return the summary."""
    from qft.check import time_validation
    from qft.io import save_figure, write_json
    from qft.plotting import new_axes, plot_step_envelope

    r = time_validation(problem)
    ax = plot_step_envelope(r["t"], r["responses"], r["lower"], r["upper"],
                            title=f"step responses of F T, {r['n_plants']} plants, vs TL/TU steps")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("output / reference step")
    save_figure(ax.figure, os.path.join(out, "step_envelope.png"))
    ax = new_axes((10, 5))
    for row in r["disturbance"]:
        ax.plot(r["t"], row, color="tab:red", lw=0.6, alpha=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("output per unit input-disturbance step")
    ax.set_title("plant-input disturbance step, every plant")
    ax.grid(True, alpha=0.3)
    save_figure(ax.figure, os.path.join(out, "disturbance_step.png"))
    summary = {k: v for k, v in r.items() if k not in ("t", "responses", "lower", "upper", "disturbance")}
    write_json(os.path.join(out, "time.json"), summary)
    click.echo(f"time domain: {'PASS' if r['passed'] else 'FAIL'}: worst excursion outside the TL/TU step envelope "
               f"{r['worst_excursion']:.4g} at t = {r['at_time_s']:.3g} s ({r['cases_outside']} of {r['n_plants']} "
               f"plants outside); disturbance step peak {r['disturbance_peak']:.4g}")
    return summary


@cli.command()
@spec_argument
@out_option
@controller_option
@prefilter_option
@phase_option
@points_option
@svg_option
@click.option("--time-budget", "time_budget", type=click.FloatRange(min=0, min_open=True), default=None,
              metavar="S", help="Stop (exit 1, design unverified) if the work takes longer than S seconds; "
                                "with --auto, the search budget (default 30 s).")
@click.option("--auto", is_flag=True, help="Design the controller (and prefilter) automatically from the "
                                           "spec's element structure.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the automatic search.")
@click.option("--design-frequencies-only", "df_only", is_flag=True,
              help="With --auto: enforce the bounds at the design frequencies only (the dense check may fail).")
@click.option("--time", "time_check", is_flag=True,
              help="Also validate in the time domain (step envelope, disturbance step) into OUT/time.")
@click.option("--tracking-share", type=click.FloatRange(min=0, max=1, min_open=True), default=None,
              help="With --auto: the share (in dB) of the tracking corridor the loop's spread may use; the rest "
                   "is left for the prefilter. Default 0.8 when a prefilter is designed, else 1.")
@_handle_errors
def design(spec, out, controller, prefilter, phase_step, points, svg, time_budget, auto, seed, df_only,
           time_check, tracking_share):
    """Templates, bounds, Nichols chart and check into OUT, with a summary.

    With --auto, first find the controller of least high-frequency gain for
    the spec's structure, then the prefilter, and write them as
    OUT/design.yaml.  The exit code follows the check: 0 pass, 1 fail.
    """
    from qft.bounds import compute_bounds
    from qft.check import check_problem, cost_text
    from qft.errors import SpecError
    from qft.io import write_bounds_csv, write_json, write_templates_csv, write_text
    from qft.plotting import plot_templates
    from qft.templates import compute_templates

    start = time.perf_counter()
    _phase_step(phase_step)
    problem = _load(spec, controller, prefilter)
    auto_info = None
    if auto:
        problem, auto_info = _auto_design(problem, out, time_budget or 30.0, seed, not df_only, points,
                                          tracking_share)
        start = time.perf_counter()
        time_budget = None
    if problem.controller is None and problem.controller_structure is not None:
        raise SpecError("controller: the controller has free parameters or an auto gain: run qft design --auto")
    if problem.controller is None:
        raise SpecError("controller: no controller to check; give one in the spec or with --controller")
    state = {}

    def step_templates():
        state["tpl"] = compute_templates(problem)
        write_templates_csv(os.path.join(out, "templates.csv"), state["tpl"])
        _save(plot_templates(state["tpl"]), out, "templates", svg)

    def step_bounds():
        state["bounds"] = compute_bounds(problem, phase_step, templates=state["tpl"])
        write_bounds_csv(os.path.join(out, "bounds.csv"), state["bounds"])

    def step_chart():
        _save_charts(problem, state["bounds"], out, svg)

    def step_check():
        state["report"], state["cost"] = check_problem(problem, points=points)

    steps = [("templates", step_templates), ("bounds", step_bounds), ("chart", step_chart), ("check", step_check)]
    done = []
    with click.progressbar(steps, label="qft design", item_show_func=lambda s: s[0] if s else "",
                           file=sys.stderr) as bar:
        for name, fn in bar:
            if time_budget is not None and time.perf_counter() - start > time_budget:
                break
            fn()
            done.append(name)
    elapsed = time.perf_counter() - start
    if "report" not in state:
        click.echo(f"time budget of {time_budget:g} s used up after {', '.join(done) or 'nothing'} "
                   f"({elapsed:.1f} s): the design is NOT verified", err=True)
        sys.exit(EXIT_FAIL)

    report = state["report"]
    tpl = state["tpl"]
    time_summary = _time_validation(problem, os.path.join(out, "time")) if time_check else None
    sampling = {p.name: {"points": p.points, "range": [p.lo, p.hi], "spacing": p.spacing}
                for p in problem.plant.parameters}
    summary = {
        "spec": {"name": problem.name, "path": problem.source, "sha256": problem.sha256},
        "plants": int(tpl.values.shape[0]),
        "template_sampling": sampling,
        "phase_step_deg": phase_step,
        "notes": _bounds_summary(problem, state["bounds"]),
        "elapsed_s": round(elapsed, 3),
        "check": report.to_dict(),
    }
    cost_lines = []
    if time_summary is not None:
        summary["time"] = time_summary
        cost_lines.append(f"time domain: {'PASS' if time_summary['passed'] else 'FAIL'} (worst excursion "
                          f"{time_summary['worst_excursion']:.4g} of the step)")
    if auto_info is not None:
        summary["auto"] = auto_info
        cost_lines.append(auto_info["text"])
    if state["cost"] is not None:
        summary["check"]["realization"] = state["cost"]
        cost_lines = cost_text(state["cost"])
    grid = ", ".join(f"{k}: {v['points']} points" for k, v in sampling.items())
    text = "\n".join([f"qft design: {problem.name}", f"spec: {problem.source} (sha256 {problem.sha256})",
                      f"plants: {tpl.values.shape[0]} ({grid} + nominal); phase step {phase_step:g} deg",
                      *summary["notes"], "", report.to_text(), *cost_lines, ""])
    write_text(os.path.join(out, "summary.txt"), text)
    write_json(os.path.join(out, "summary.json"), summary)
    click.echo(text)
    click.echo(f"wrote templates.csv, templates.png, bounds.csv, nichols*.png, summary.txt, summary.json to {out}")
    sys.exit(0 if report.passed and (time_summary is None or time_summary["passed"]) else EXIT_FAIL)


@cli.command("export")
@spec_argument
@out_option
@click.option("--rate", "rate_hz", type=click.FloatRange(min=0, min_open=True), default=400.0, show_default=True,
              help="Loop rate in Hz.")
@click.option("--method", type=click.Choice(["tustin", "zoh", "matched"]), default="tustin", show_default=True)
@click.option("--prewarp", "prewarp_rad_s", type=float, default=None, metavar="RAD_S",
              help="Tustin prewarp frequency (rad/s).")
@click.option("--target", "targets", default="yaml,c", show_default=True,
              help="Comma-separated: yaml, c, ardupilot, px4.")
@points_option
@_handle_errors
def export_cmd(spec, out, rate_hz, method, prewarp_rad_s, targets, points):
    """Discrete controller and prefilter for a flight stack, re-verified.

    Exit 0 when every exported loop meets what the continuous design met,
    1 when one does not (the files are still written, with the figures),
    2 when the design cannot be exported as asked (nothing is written).
    """
    from qft.export import run_export
    from qft.io import write_text

    problem = _load(spec)
    names = [t.strip() for t in targets.split(",") if t.strip()]
    stem = os.path.splitext(os.path.basename(spec))[0]
    with click.progressbar(length=4 + len(names), label="qft export", file=sys.stderr) as bar:
        result = run_export(problem, rate_hz, method, prewarp_rad_s, tuple(names), points, spec_name=stem,
                            progress=lambda label: bar.update(1))
    for fname, text in result.files.items():
        write_text(os.path.join(out, fname), text)
    click.echo("\n".join(result.lines))
    click.echo(f"wrote {', '.join(result.files)} to {out}")
    sys.exit(0 if result.passed else EXIT_FAIL)


@cli.command()
@spec_argument
@click.option("--scenario", type=click.Choice(["step", "disturbance", "square"]), required=True)
@out_option
@click.option("--attitude", type=click.Choice(["qft", "ardupilot"]), default="qft", show_default=True,
              help="Attitude controller: the exported QFT design or the ArduCopter-style baseline.")
@click.option("--position", type=click.Choice(["fuzzy", "ardupilot"]), default="fuzzy", show_default=True,
              help="Position controller (square scenario).")
@_handle_errors
def simulate(spec, scenario, out, attitude, position):
    """Fly the nonlinear quadrotor for every case of the family (flight spec).

    step: exit 1 if a normalized response leaves the TL/TU step envelope.
    square: also flies the baselines and writes the comparison table.
    """
    from qft.flight import fly, load_flight_spec, step_envelope
    from qft.io import save_figure, write_csv, write_json, write_text
    from qft.export import run_export
    from qft.plotting import plot_all_cases, plot_step_envelope, plot_time_series, plot_trajectories
    from qft.spec import load_spec

    flight = load_flight_spec(spec)
    design = load_spec(flight["_design_path"])
    exp = flight.get("export", {})
    export_data = run_export(design, exp.get("rate_hz", 400.0), exp.get("method", "tustin"), targets=("yaml",),
                             points=400).data
    runs = [(attitude, position)]
    if scenario == "square":
        runs = [("qft", "fuzzy"), ("ardupilot", "ardupilot"), ("qft", "ardupilot")]
    results = {}
    with click.progressbar(length=1000 * len(runs), label=f"qft simulate {scenario}", file=sys.stderr) as bar:
        for i, (a, p) in enumerate(runs):
            done = [0]

            def progress(frac, done=done):
                step = int(frac * 1000) - done[0]
                if step > 0:
                    bar.update(step)
                    done[0] += step
            results[(a, p)] = fly(flight, scenario, export_data, a, p, progress)
    hist, metrics = results[runs[0]]
    status = 0
    lines = [f"{scenario}: {hist['x'].shape[0]} cases, attitude {runs[0][0]}, position {runs[0][1]}"]
    if scenario == "step":
        tt, y, lo, up, exc = step_envelope(metrics, design)
        ok = exc <= 1e-12
        metrics = {"scenario": "step", "cases": [{"case": k, "worst_excursion": float(e), "inside": bool(o)}
                                                 for k, (e, o) in enumerate(zip(exc, ok))],
                   "summary": {"worst_excursion": float(exc.max()), "passed": bool(ok.all()),
                               "cases_outside": int((~ok).sum())}}
        ax = plot_step_envelope(tt, y, lo, up, title="normalized nonlinear pitch steps (5, 15, 25 deg) vs TL/TU")
        save_figure(ax.figure, os.path.join(out, "step_envelope.png"))
        lines.append(f"worst excursion outside the TL/TU step envelope: {exc.max():.4g} (of the step); "
                     f"{int((~ok).sum())} of {ok.size} responses outside -> {'PASS' if ok.all() else 'FAIL'}")
        status = 0 if ok.all() else EXIT_FAIL
    elif scenario == "disturbance":
        sm = metrics["summary"]
        ax = plot_all_cases(hist, "pitch", title="pitch under the 100 g pendulum disturbance", scale=57.29577951308232,
                            ylabel="pitch (deg)")
        save_figure(ax.figure, os.path.join(out, "disturbance_pitch.png"))
        lines.append(f"peak pitch deviation {sm['peak_deg_max']:.3g} deg; time to attenuate (worst case) "
                     f"{sm['attenuation_s_max']:.3f} s ({sm['attenuation_definition']})")
    else:
        save_figure(plot_trajectories(hist, title="square trajectory at 5 m, QFT-fuzzy").figure,
                    os.path.join(out, "trajectory_xy.png"))
        save_figure(plot_time_series(hist, [("roll_d", "roll desired"), ("roll", "roll"), ("pitch_d", "pitch desired"),
                                            ("pitch", "pitch")], scale=57.29577951308232, ylabel="deg",
                                     title="attitude tracking (nominal-like case)", case=hist["x"].shape[0] // 2).figure,
                    os.path.join(out, "attitude.png"))
        save_figure(plot_time_series(hist, [("U1", "U1 (N)"), ("U2", "U2 (N m)"), ("U3", "U3 (N m)"), ("U4", "U4 (N m)")],
                                     title="control signals", case=hist["x"].shape[0] // 2).figure,
                    os.path.join(out, "controls.png"))
        header = ["controller", "axis", "MSE (mean over cases)", "MSE (worst case)", "error average deviation"]
        rows = []
        for (a, p), (_, m) in results.items():
            for axis, r in m["summary"].items():
                rows.append([f"{a} attitude + {p} position", axis, r["mse_mean"], r["mse_max"], r["avg_dev_mean"]])
        write_csv(os.path.join(out, "comparison.csv"), header, rows)
        md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        md += [f"| {r[0]} | {r[1]} | {r[2]:.4g} | {r[3]:.4g} | {r[4]:.4g} |" for r in rows]
        write_text(os.path.join(out, "comparison.md"), "\n".join(md) + "\n")
        lines += [" ".join(f"{c}" for c in r[:2]) + f": MSE {r[2]:.4g}, avg dev {r[4]:.4g}" for r in rows]
    write_json(os.path.join(out, "metrics.json"), metrics)
    if metrics.get("cases"):
        keys = sorted({k for c in metrics["cases"] for k in c})
        write_csv(os.path.join(out, "metrics.csv"), keys, [[c.get(k, "") for k in keys] for c in metrics["cases"]])
    click.echo("\n".join(lines))
    sys.exit(status)


def _auto_design(problem, out, budget, seed, dense, points, tracking_share=None):
    """Run the automatic design; write OUT/design.yaml; return the designed problem and a summary."""
    import dataclasses
    import math

    import yaml

    from qft.errors import SpecError
    from qft.io import write_text
    from qft.shaping import design_controller, design_prefilter, synthesize_prefilter

    if problem.controller_structure is None or not problem.controller_structure.auto_gain:
        raise SpecError("controller: --auto needs the controller as a list of elements with 'gain: auto'")
    f_struct = problem.prefilter_structure
    c_budget = budget * (0.85 if f_struct is not None and f_struct.free else 0.95)
    with click.progressbar(length=1000, label="qft design --auto", file=sys.stderr) as bar:
        done = [0]

        def progress(frac):
            step = int(frac * 1000) - done[0]
            if step > 0:
                bar.update(step)
                done[0] += step

        cd = design_controller(problem, time_budget_s=c_budget, seed=seed, dense=dense, progress=progress,
                               points=points, tracking_share=tracking_share)
    pf_info, F = None, problem.prefilter
    if problem.prefilter_synthesis is not None:
        nn, nd = problem.prefilter_synthesis
        F, t = synthesize_prefilter(problem, cd.realized, nn, nd, extra_degrees=2)
        used = F.rational()
        pf_info = {"expression": str(F), "method": f"LP on |F|^2, asked degrees {nn}/{nd} in w^2, used "
                                                   f"{used.num.size - 1}/{used.den.size - 1}",
                   "window_kept": t}
    elif f_struct is not None and not f_struct.is_fixed:
        F, vals, pos, mdb = design_prefilter(problem, cd.realized, f_struct, time_budget_s=max(budget - c_budget, 2.0),
                                             seed=seed)
        pf_info = {"expression": str(F), "worst_normalized_position": pos, "worst_margin_db": mdb}
    designed = dataclasses.replace(problem, controller=cd.expression, prefilter=F,
                                   controller_structure=None, prefilter_structure=None)
    data = dict(problem.raw)
    data["controller"] = cd.to_yaml()
    if problem.prefilter_synthesis is not None:
        data["prefilter"] = str(F)
    elif f_struct is not None and not f_struct.is_fixed:
        data["prefilter"] = f_struct.instantiate(vals).to_yaml()
    info = {"hf_gain": cd.hf_gain, "hf_gain_db": 20 * math.log10(abs(cd.hf_gain)), "relative_degree": cd.relative_degree,
            "mode": cd.mode, "seed": seed, "evaluations": cd.evaluations, "elapsed_s": round(cd.elapsed_s, 2),
            "margin_db": cd.margin_db, "controller": str(cd.expression), "prefilter": pf_info}
    info["text"] = (f"automatic design ({cd.mode}, seed {seed}, {cd.evaluations} shapes in {cd.elapsed_s:.1f} s): "
                    f"C(s) = {cd.expression}; realized high-frequency gain {cd.hf_gain:.6g} "
                    f"({info['hf_gain_db']:.2f} dB), relative degree {cd.relative_degree}")
    header = (f"# Designed by `qft design --auto` (seed {seed}, {cd.mode}); realized high-frequency gain "
              f"{cd.hf_gain:.6g} (lim s^{cd.relative_degree} C(s)).\n")
    write_text(os.path.join(out, "design.yaml"), header + yaml.safe_dump(data, sort_keys=False, width=100))
    click.echo(info["text"])
    if pf_info and "window_kept" in pf_info:
        click.echo(f"prefilter F(s) = {F} ({pf_info['method']}): centred with {pf_info['window_kept']:.3f} of the "
                   "free window kept on each side (1 = exactly centred, 0 = touching an edge)")
    elif pf_info:
        click.echo(f"prefilter F(s) = {F}: worst normalized position in the corridor {pf_info['worst_normalized_position']:.3f}"
                   f" (0.5 = centred), worst margin {pf_info['worst_margin_db']:+.3f} dB")
    return designed, info


def main():
    cli(prog_name="qft")


if __name__ == "__main__":
    main()
