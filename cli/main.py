"""``qft`` command line: parse options, call the library, print and write what it returns.

Exit codes: 0 success (or a design that passes), 1 a design that fails its
specs (or a time budget that ran out before it was verified), 2 bad input or
usage (nothing written), 3 an internal error (a bug: one line asking for a
report; the traceback only with ``--debug`` or ``QFT_DEBUG=1``), 130 / 143
interrupted by SIGINT / SIGTERM (nothing written).  Heavy modules are imported
inside commands so that ``qft --help`` starts fast.
"""

from __future__ import annotations

import math
import os
import sys
import time
import traceback

import click

EXIT_PASS = 0
EXIT_FAIL = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_SIGINT = 130
EXIT_SIGTERM = 143


#: Seeds of the automatic search: numpy's Generator accepts 0 .. 2**32 - 1.
MAX_SEED = 2 ** 32 - 1
#: Longest --time-budget accepted (s): a day.  A longer budget is a typo.
MAX_TIME_BUDGET_S = 86_400.0
#: --points (dense grid of the check): above this the check needs more memory
#: than the 2 GB limit for 10^4 plants.
MAX_POINTS = 20_000
#: Smallest --phase-step (deg): 0.01 deg gives 36 001 phases per frequency.
MIN_PHASE_STEP_DEG = 0.01


def _caret(problem: str) -> str:
    """An expression error without its spec line (e.g. from ``--controller``): the text, a caret under the position."""
    import re

    m = re.search(r"at position (\d+) in '((?:[^'\\]|\\.)*)'", problem)
    if m is None or "\n" in problem or len(m.group(2)) > 200:
        return problem
    return f"{problem}\n      {m.group(2)}\n      {' ' * (int(m.group(1)) - 1)}^"


def _echo_problems(exc) -> None:
    """One line per problem (``_say`` escapes control characters); expression errors get a caret."""
    problems = [_caret(str(p)) for p in (getattr(exc, "problems", None) or [str(exc)])]
    if len(problems) > 1:
        click.echo(f"error: {len(problems)} problem(s) in the input:", err=True)
        for p in problems:
            _say(f"  - {p}", err=True)
    else:
        _say(f"error: {problems[0]}", err=True)


def _say(text: str, err: bool = False) -> None:
    """Print ``text`` with control characters (other than newline and tab) escaped: names come from users."""
    from qft.outdir import escape_control

    click.echo(escape_control(str(text)), err=err)


def _committed() -> None:
    """The command's output is in place: from here on an interrupt must not turn into 130/143."""
    from qft.outdir import ignore_signals_from_now

    ignore_signals_from_now()


def _debug(flag: bool = False) -> bool:
    return flag or os.environ.get("QFT_DEBUG", "") not in ("", "0")


def _finite(name, lo=None, hi=None, lo_open=False):
    """A click callback: the value must be a finite float in [lo, hi] (or (lo, hi])."""
    def check(ctx, param, value):
        if value is None:
            return value
        if not math.isfinite(value):
            raise click.BadParameter(f"must be a finite number, got {value!r}", param_hint=name)
        if lo is not None and (value < lo or (lo_open and value == lo)):
            raise click.BadParameter(f"must be {'>' if lo_open else '>='} {lo:g}, got {value!r}", param_hint=name)
        if hi is not None and value > hi:
            raise click.BadParameter(f"must be <= {hi:g}, got {value!r}", param_hint=name)
        return value
    return check


def _phase_step(ctx, param, value):
    from qft.bounds import phase_grid
    from qft.errors import SpecError

    _finite("--phase-step", MIN_PHASE_STEP_DEG)(ctx, param, value)
    try:
        phase_grid(value)
    except SpecError as exc:
        raise click.BadParameter(str(exc), param_hint="--phase-step") from None
    return value


def _load(spec_path, controller=None, prefilter=None):
    from qft.spec import load

    problem, design = load(spec_path)
    return problem, design.with_filters(controller, prefilter)


def _save_figures(out, figures, svg=False):
    """Save ``{name: Figure}`` as PNG (and SVG) into the staging folder ``out``."""
    names = []
    for name, fig in figures.items():
        for ext in ("png", "svg") if svg else ("png",):
            fig.savefig(out.path(f"{name}.{ext}"), format=ext)
            names.append(f"{name}.{ext}")
    return names


spec_argument = click.argument("spec", type=click.Path(dir_okay=False))
out_option = click.option("--out", "out", type=click.Path(file_okay=False), required=True,
                          help="Output folder (created if missing; a run replaces the files of an earlier run).")
phase_option = click.option("--phase-step", "phase_step", type=float, default=1.0, show_default=True,
                            callback=_phase_step,
                            help=f"Phase grid of the bounds in degrees (divides 360, >= {MIN_PHASE_STEP_DEG:g}).")
svg_option = click.option("--svg", is_flag=True, help="Also write SVG charts.")
controller_option = click.option("--controller", default=None, metavar="EXPR",
                                 help="Controller C(s), overriding the spec's.")
prefilter_option = click.option("--prefilter", default=None, metavar="EXPR",
                                help="Prefilter F(s), overriding the spec's.")
def _limits(name):
    """A click callback: ``LO,HI`` (two finite numbers, LO < HI) -> ``(lo, hi)``."""
    def parse(ctx, param, value):
        if value is None:
            return None
        parts = str(value).replace(":", ",").split(",")
        try:
            lo, hi = (float(x) for x in parts)
        except ValueError:
            raise click.BadParameter(f"expected LO,HI (two numbers, e.g. -30,40), got {value!r}",
                                     param_hint=name) from None
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
            raise click.BadParameter(f"expected two finite numbers with LO < HI, got {value!r}", param_hint=name)
        return (lo, hi)
    return parse


ylim_option = click.option("--ylim", default=None, metavar="LO,HI", callback=_limits("--ylim"),
                           help="Magnitude window of the Nichols charts in dB (default: the crossover region).")
xlim_option = click.option("--xlim", default=None, metavar="LO,HI", callback=_limits("--xlim"),
                           help="Phase window of the Nichols charts in degrees (default -360,0).")
points_option = click.option("--points", type=click.IntRange(min=10, max=MAX_POINTS), default=1000,
                             show_default=True, help="Dense-grid points of the closed-loop check (before refinement).")


class _Group(click.Group):
    """The command group: every error a command raises becomes its exit code (also under CliRunner)."""

    def invoke(self, ctx):
        import warnings

        try:
            with warnings.catch_warnings():
                # numpy/scipy numerical warnings (overflow in a tail, an ill-conditioned solve) are not messages
                # for the user: verdicts and errors say what matters; the filters are restored afterwards
                warnings.simplefilter("ignore", RuntimeWarning)
                return super().invoke(ctx)
        except (SystemExit, click.exceptions.Exit):
            raise
        except BaseException as exc:   # noqa: BLE001 - mapped to 2 (input), 3 (bug) or 130
            sys.exit(_exit_code(exc, bool(ctx.params.get("debug"))))


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="qft-toolkit", prog_name="qft")
@click.option("--debug", is_flag=True, help="Show the traceback of an internal error (also QFT_DEBUG=1).")
def cli(debug):
    """Quantitative Feedback Theory robust control design.

    A spec file (YAML) describes an uncertain plant, design frequencies and
    performance specs; qft computes templates, exact bounds on the Nichols
    chart, and checks a controller and prefilter against them.

    Exit codes: 0 pass, 1 the design fails a spec, 2 bad input or usage,
    3 internal error, 130/143 interrupted.
    """


@cli.command()
@spec_argument
@out_option
@svg_option
def templates(spec, out, svg):
    """Plant templates at the design frequencies: templates.csv, templates.png."""
    from qft.io import templates_csv_text
    from qft.outdir import OutputDir
    from qft.plotting import plot_templates
    from qft.spec import load_spec
    from qft.templates import compute_templates

    problem = load_spec(spec)
    tpl = compute_templates(problem)
    with OutputDir(out, command="templates", inputs=(spec,)) as od:
        od.write_text("templates.csv", templates_csv_text(tpl))
        names = _save_figures(od, {"templates": plot_templates(tpl).figure}, svg)
    _say(f"{tpl.values.shape[0]} plants x {tpl.omega.size} frequencies -> "
               f"{os.path.join(out, 'templates.csv')}, {', '.join(names)}")


@cli.command()
@spec_argument
@out_option
@phase_option
@svg_option
@xlim_option
@ylim_option
def bounds(spec, out, phase_step, svg, xlim, ylim):
    """Exact bounds of every spec and their intersection: bounds.csv, nichols*.png."""
    from qft.bounds import compute_bounds
    from qft.io import bounds_csv_text
    from qft.outdir import OutputDir
    from qft.pipeline import bounds_notes
    from qft.plotting import nichols_figures

    problem, design = _load(spec)
    b = compute_bounds(problem, phase_step_deg=phase_step)
    loop = design.loop() if design.controller is not None else None
    with OutputDir(out, command="bounds", inputs=(spec,)) as od:
        od.write_text("bounds.csv", bounds_csv_text(b))
        names = _save_figures(od, nichols_figures(problem, b, loop, xlim=xlim, ylim=ylim), svg)
    for line in bounds_notes(problem, b):
        _say(line)
    _say(f"{len(b.lo_db)} forbidden intervals -> {os.path.join(out, 'bounds.csv')}, {', '.join(names)}")


def _write_json_option(path, data):
    """``--json FILE`` (``-`` for stdout), refused for devices, FIFOs and /proc paths."""
    from qft.io import json_text
    from qft.outdir import write_file_atomic

    text = json_text(data)
    if path == "-":
        click.echo(text, nl=False)
    else:
        write_file_atomic(path, text, option="--json")


@cli.command()
@spec_argument
@controller_option
@prefilter_option
@click.option("--json", "json_path", type=str, default=None, metavar="FILE",
              help="Also write the report as JSON to FILE ('-' for standard output, the text report then goes "
                   "to standard error).")
@points_option
@click.option("--time", "time_dir", type=click.Path(file_okay=False), default=None, metavar="DIR",
              help="Also validate in the time domain: step responses of F T of every plant against the TL/TU "
                   "steps, and the disturbance step response (PNG and JSON into DIR); a response outside the "
                   "envelope fails the check.")
@click.option("--certify", is_flag=True,
              help="Prove the verdict for every plant of the continuous parameter box (branch and bound), not "
                   "only the grid; exit 1 unless proved.")
@click.option("--certify-budget", "certify_budget", type=float, default=30.0, show_default=True, metavar="S",
              callback=_finite("--certify-budget", 0.0, MAX_TIME_BUDGET_S, lo_open=True),
              help="Time budget of --certify in seconds.")
@click.option("--junit", "junit_path", type=str, default=None, metavar="FILE",
              help="Also write the verdict as JUnit XML (one test case per spec and check section).")
@click.option("--watch", is_flag=True,
              help="Re-check every time the spec file is saved (Ctrl-C to stop; the exit code is the last verdict's).")
@click.option("--watch-runs", "watch_runs", type=click.IntRange(min=1), default=None, hidden=True,
              help="With --watch: stop after this many checks (for tests).")
def check(spec, controller, prefilter, json_path, points, time_dir, certify, certify_budget, junit_path, watch,
          watch_runs):
    """Check a controller (and prefilter): exit 0 if every spec holds, 1 if not."""
    args = (spec, controller, prefilter, json_path, points, time_dir, certify, certify_budget, junit_path)
    if not watch:
        sys.exit(_check_once(*args))
    sys.exit(_watch(spec, lambda: _check_once(*args, committed=False), watch_runs))


def _spec_stamp(path):
    try:
        st = os.stat(path)
        return (st.st_mtime_ns, st.st_size)
    except OSError:
        return None


def _watch(spec, run_once, max_runs=None, poll_s=0.1):
    """Run ``run_once`` now and again on every save of ``spec``; return the last exit code (Ctrl-C stops)."""
    import time

    from qft.errors import QFTError

    code, runs = EXIT_BAD_INPUT, 0
    stamp = _spec_stamp(spec)
    try:
        while True:
            start = time.perf_counter()
            try:
                code = run_once()
            except QFTError as exc:       # a half-edited spec: say what is wrong and wait for the next save
                _echo_problems(exc)
                code = EXIT_BAD_INPUT
            runs += 1
            click.echo(f"--- checked in {time.perf_counter() - start:.2f} s at {time.strftime('%H:%M:%S')}; "
                       f"watching {spec} (Ctrl-C to stop) ---", err=True)
            if max_runs is not None and runs >= max_runs:
                return code
            while True:
                time.sleep(poll_s)
                new = _spec_stamp(spec)
                if new != stamp and new is not None:
                    stamp = new
                    time.sleep(0.05)          # let the editor finish writing
                    stamp = _spec_stamp(spec) or stamp
                    break
    except KeyboardInterrupt:
        click.echo("stopped watching", err=True)
        return code


def _check_once(spec, controller, prefilter, json_path, points, time_dir, certify, certify_budget, junit_path=None,
                committed=True):
    """One ``qft check``: print the report (and write --json, --time, --junit), return the exit code."""
    from qft.check import check_problem
    from qft.outdir import OutputDir, check_distinct, check_output_file
    from qft.pipeline import overall_line

    if json_path not in (None, "-"):
        check_output_file(json_path, option="--json")
    if junit_path is not None:
        check_output_file(junit_path, option="--junit")
    if json_path == "-" and junit_path == "-":
        raise click.BadParameter("--json and --junit cannot both be standard output (-)", param_hint="--junit")
    check_distinct({"--json": json_path, "--junit": junit_path}, inputs=(spec,))
    t_start = time.perf_counter()
    problem, design = _load(spec, controller, prefilter)
    report, cost = check_problem(problem, design, points=points)
    cert = None
    if certify:
        from qft.certify.verdict import certify_design, with_certificate

        cert = certify_design(problem, design.loop(), certify_budget)
        report = with_certificate(report, cert)
    data = report.to_dict()
    lines = [report.to_text(final=False)]
    passed = report.passed
    parts: list[tuple[str, bool | str]] = [("frequency domain", report.passed)]
    if cost is not None:
        lines += cost.lines()
        data["realization"] = cost.to_dict()
    tv = None
    if time_dir is not None:
        from qft.timedomain import time_validation

        tv = time_validation(problem, design)
        data["time"] = tv.to_dict()
        lines += tv.lines()
        passed = passed and tv.passed
        parts.append(("time domain", tv.passed))
    if cert is not None:
        data["certify"] = cert.to_dict()
        lines += cert.lines()
        passed = passed and cert.proved
        parts.append(("parameter box certificate", True if cert.proved else cert.status.upper()))
    data["overall_passed"] = passed
    lines.append(overall_line(parts))
    if tv is not None:
        from qft.plotting import time_figures

        with OutputDir(time_dir, command="check --time", option="--time", inputs=(spec,)) as od:
            _save_figures(od, time_figures(tv))
            od.write_text("time.json", _json_text(tv.to_dict()))
        lines.insert(len(lines) - 1, f"wrote {', '.join(od.written)} to {time_dir}")
    if json_path:
        _write_json_option(json_path, data)
    if junit_path is not None:
        from qft.junit import junit_xml
        from qft.outdir import write_file_atomic

        write_file_atomic(junit_path, junit_xml(report, os.path.basename(spec), time_validation=tv,
                                                certificate=cert, elapsed_s=time.perf_counter() - t_start),
                          option="--junit")
    if committed:
        _committed()
    _say("\n".join(lines), err="-" in (json_path, junit_path))     # stdout holds the JSON or the XML
    return EXIT_PASS if passed else EXIT_FAIL


def _json_text(data):
    from qft.io import json_text
    from qft.report import json_clean

    return json_text(json_clean(data))


def _progress_bar(length, label):
    return click.progressbar(length=length, label=label, file=sys.stderr)


def _fraction_callback(bar):
    done = [0]

    def progress(frac):
        step = int(frac * 1000) - done[0]
        if step > 0:
            bar.update(step)
            done[0] += step
    return progress


@cli.command()
@spec_argument
@out_option
@controller_option
@prefilter_option
@phase_option
@points_option
@svg_option
@click.option("--time-budget", "time_budget", type=float, default=None, metavar="S",
              callback=_finite("--time-budget", 0.0, MAX_TIME_BUDGET_S, lo_open=True),
              help="Stop (exit 1, design unverified) if the work takes longer than S seconds; "
                   "with --auto, the search budget (default 30 s).")
@click.option("--auto", is_flag=True, help="Design the controller (and prefilter) automatically from the "
                                           "spec's element structure.")
@click.option("--seed", type=click.IntRange(0, MAX_SEED), default=0, show_default=True,
              help="Seed of the automatic search.")
@click.option("--design-frequencies-only", "df_only", is_flag=True,
              help="With --auto: the same as --posing design-frequencies.")
@click.option("--posing", type=click.Choice(["design-frequencies", "stability-dense", "dense"]), default=None,
              help="With --auto: where the bounds are enforced: at the design frequencies only (the dense check "
                   "may fail), the stability margin also on the dense grid (QFTbx's 'extended' posing), or every "
                   "spec densely (the default).")
@click.option("--margin-db", "margin_db", type=float, default=0.2, show_default=True,
              callback=_finite("--margin-db", 0.0, 20.0),
              help="With --auto: the weight margin, dB every weight but tracking is lowered by (0 = none).")
@click.option("--gain-margin-db", "gain_margin_db", type=float, default=0.05, show_default=True,
              callback=_finite("--gain-margin-db", 0.0, 20.0),
              help="With --auto: dB the gain is kept inside its admissible interval (0 = none).")
@click.option("--search", type=click.Choice(["global", "certified"]), default="global", show_default=True,
              help="With --auto: the multi-start search, or interval branch and bound (at most 4 free "
                   "parameters with the gain; the only mode that may prove no controller exists).")
@click.option("--certified", "certified", is_flag=True, help="With --auto: the same as --search certified.")
@click.option("--whole-axis-decades", "whole_axis_decades", type=float, default=0.0, show_default=True,
              callback=_finite("--whole-axis-decades", 0.0, 6.0),
              help="With --search certified: also judge the weight specs this many decades beyond the dense "
                   "grid (a proof then says no controller passes the check and meets every weight spec at "
                   "every frequency).")
@click.option("--time", "time_check", is_flag=True,
              help="Also validate in the time domain (step envelope, disturbance step) into OUT/time.")
@click.option("--tracking-share", type=float, default=None, callback=_finite("--tracking-share", 0.0, 1.0, True),
              help="With --auto: the share (in dB) of the tracking corridor the loop's spread may use; the rest "
                   "is left for the prefilter. Default 0.8 when a prefilter is designed, else 1.")
@click.option("--charts", type=click.Choice(["combined", "all"]), default="combined", show_default=True,
              help="Nichols charts: the one chart of every spec together, or also one chart per spec.")
@xlim_option
@ylim_option
def design(spec, out, controller, prefilter, phase_step, points, svg, time_budget, auto, seed, df_only,
           posing, margin_db, gain_margin_db, search, certified, whole_axis_decades, time_check, tracking_share, charts,
           xlim, ylim):
    """Templates, bounds, Nichols chart and check into OUT, with a summary.

    With --auto, first find the controller of least high-frequency gain for
    the spec's structure, then the prefilter, and write them as
    OUT/design.yaml.  The exit code follows the check: 0 pass, 1 fail.
    """
    from qft.forkjobs import run_jobs
    from qft.io import bounds_csv_text, templates_csv_text
    from qft.outdir import OutputDir
    from qft.pipeline import run_design, summary
    from qft.plotting import nichols_figures, plot_templates, preload, time_figures

    if df_only and posing not in (None, "design-frequencies"):
        raise click.UsageError(f"--design-frequencies-only contradicts --posing {posing}")
    posing = "design-frequencies" if df_only else (posing or "dense")
    search = "certified" if certified else search
    if whole_axis_decades > 0 and search != "certified":
        raise click.UsageError("--whole-axis-decades: only with --search certified")
    problem, des = _load(spec, controller, prefilter)
    if not auto:
        des.require_loop()
    with OutputDir(out, command="design", inputs=(spec,)) as od:      # the lock is held for the whole run
        auto_result = None
        if auto:
            from qft.autodesign import auto_design

            with _progress_bar(1000, "qft design --auto") as bar:
                auto_result = auto_design(problem, des, time_budget or 30.0, seed, posing != "design-frequencies",
                                          points, tracking_share, progress=_fraction_callback(bar), posing=posing,
                                          margin_db=margin_db, gain_margin_db=gain_margin_db, search=search,
                                          whole_axis_decades=whole_axis_decades)
            des = auto_result.design
            _say("\n".join(auto_result.lines))
            time_budget = None
        steps = ["templates", "bounds", "check"] + (["time"] if time_check else [])
        with _progress_bar(len(steps), "qft design") as bar:
            run = run_design(problem, des, phase_step, points, time_budget, time_check,
                             progress=lambda name: bar.update(1))
        written = []
        if auto_result is not None:
            od.write_text("design.yaml", auto_result.yaml_text)
            written.append("design.yaml")
        charts_jobs = []                 # drawn side by side in forked processes (qft.forkjobs)
        tpl, bnd = run.templates, run.bounds
        if tpl is not None:
            od.write_text("templates.csv", templates_csv_text(tpl))
            written.append("templates.csv")
            charts_jobs.append(lambda: _save_figures(od, {"templates": plot_templates(tpl).figure}, svg))
        if bnd is not None:
            od.write_text("bounds.csv", bounds_csv_text(bnd))
            written.append("bounds.csv")
            charts_jobs.insert(0, lambda: _save_figures(od, nichols_figures(problem, bnd, des.loop(), charts,
                                                                             run.report, xlim, ylim), svg))
        if len(charts_jobs) > 1:
            preload()                    # imported once, before the fork
        written += run_jobs(charts_jobs)
        if not run.verified:
            message = (f"time budget of {time_budget:g} s used up after {', '.join(run.steps_done) or 'nothing'} "
                       f"({run.elapsed_s:.1f} s): the design is NOT verified")
            od.write_text("summary.txt", message + "\n")
            _say(message, err=True)
            written.append("summary.txt")
        else:
            data, text = summary(problem, run, None if auto_result is None else auto_result.info)
            if run.time is not None:
                sub = od.subdir("time")
                written += [f"time/{n}" for n in _save_figures(sub, time_figures(run.time), svg)]
                sub.write_text("time.json", _json_text(run.time.to_dict()))
                written.append("time/time.json")
            od.write_text("summary.txt", text)
            od.write_text("summary.json", _json_text(data))
            written += ["summary.txt", "summary.json"]
            _say(text)
    _say(f"wrote {', '.join(od.written or written)} to {out}")
    sys.exit(EXIT_PASS if run.passed else EXIT_FAIL)


@cli.command("export")
@spec_argument
@out_option
@click.option("--rate", "rate_hz", type=float, default=None,
              callback=_finite("--rate", 0.0, 100_000.0, lo_open=True),
              help="Loop rate in Hz [default: 400, or a stack design's own loop rate].")
@click.option("--method", type=click.Choice(["tustin", "zoh", "matched"]), default="tustin", show_default=True)
@click.option("--prewarp", "prewarp_rad_s", type=float, default=None, metavar="RAD_S",
              callback=_finite("--prewarp", 0.0, lo_open=True), help="Tustin prewarp frequency (rad/s).")
@click.option("--target", "targets", default=None,
              help="Comma-separated: yaml, c, ardupilot, px4  [default: yaml,c; a stack design adds its own "
                   "parameter file].")
@click.option("--vehicle-id", type=click.IntRange(1, 255), default=None,
              help="QGroundControl vehicle id of a PX4 .params file  [default: 1].")
@points_option
def export_cmd(spec, out, rate_hz, method, prewarp_rad_s, targets, vehicle_id, points):
    """Discrete controller and prefilter for a flight stack, re-verified.

    Exit 0 when the continuous design passes and every exported loop meets
    what it met, 1 when not (the files are still written, with the figures),
    2 when the design cannot be exported as asked (nothing is written).
    """
    from qft.export import run_export
    from qft.outdir import OutputDir

    problem, des = _load(spec)
    if targets is None:
        targets = "yaml,c" + (f",{des.stack.name}" if des.stack is not None else "")
    names = tuple(t.strip() for t in targets.split(",") if t.strip())
    if not names:
        raise click.BadParameter("give at least one of yaml, c, ardupilot, px4", param_hint="--target")
    if vehicle_id is not None and "px4" not in names:
        raise click.BadParameter("applies to a PX4 .params file only (add px4 to --target, or leave it out)",
                                 param_hint="--vehicle-id")
    vehicle_id = 1 if vehicle_id is None else vehicle_id
    stem = os.path.splitext(os.path.basename(spec))[0]
    # every target is checked before anything is computed at length: a refusal writes nothing
    with _progress_bar(4 + len(names), "qft export") as bar:
        if rate_hz is None:
            rate_hz = des.stack.loop_rate_hz if des.stack is not None else \
                problem.implementation.rate_hz if problem.implementation is not None else 400.0
        result = run_export(problem, des, rate_hz, method, prewarp_rad_s, names, points, spec_name=stem,
                            progress=lambda label: bar.update(1), vehicle_id=vehicle_id)
    with OutputDir(out, command="export", inputs=(spec,)) as od:
        for fname, text in result.files.items():
            od.write_text(fname, text)
    _say("\n".join(result.lines))
    _say(f"wrote {', '.join(result.files)} to {out}")
    sys.exit(EXIT_PASS if result.passed else EXIT_FAIL)


@cli.command()
@spec_argument
@click.option("--scenario", type=click.Choice(["step", "disturbance", "square", "chirp"]), required=True)
@out_option
@click.option("--attitude", type=click.Choice(["qft", "ardupilot", "px4"]), default="qft", show_default=True,
              help="Attitude controller: the design (its exported filters, or a stack design's firmware loop), or the "
                   "ArduCopter (baseline gains) or PX4 (shipped defaults) firmware loop with its default filters.")
@click.option("--position", type=click.Choice(["fuzzy", "ardupilot"]), default="fuzzy", show_default=True,
              help="Position controller (every scenario; the square flight also flies the comparison set).")
@click.option("--cases", type=click.IntRange(1, 2000), default=None, metavar="N",
              help="Monte-Carlo: fly N cases drawn uniformly from the family's parameter box instead of its grid "
                   "(every configuration flown); the metrics' mean, worst and percentiles are reported.")
@click.option("--seed", type=click.IntRange(0, MAX_SEED), default=None,
              help="With --cases: seed of the draw (default 0).")
def simulate(spec, scenario, out, attitude, position, cases, seed):
    """Fly the nonlinear quadrotor for every case of the family (flight spec).

    step: exit 1 if a normalized response leaves the TL/TU step envelope.
    square: also flies the baselines and writes the comparison table.
    Every configuration's cases fly in one batched run (compiled with the `fast` extra's numba).
    """
    from qft.flight import render_simulation, run_simulation
    from qft.io import csv_text
    from qft.outdir import OutputDir

    if seed is not None and cases is None:
        raise click.UsageError("--seed: only with --cases (the grid has no draw)")
    if cases is not None and scenario == "chirp":
        raise click.UsageError("--cases: the chirp experiment flies the nominal vehicle only")
    with _progress_bar(1000, f"qft simulate {scenario}") as bar:
        result = run_simulation(spec, scenario, attitude, position, progress=_fraction_callback(bar), cases=cases,
                                seed=0 if seed is None else seed)
    with OutputDir(out, command="simulate", inputs=(spec,)) as od:
        _save_figures(od, render_simulation(result))
        od.write_text("metrics.json", _json_text(result.metrics))
        for name, (header, rows) in result.tables.items():
            od.write_text(name, csv_text(header, rows))
        for name, text in result.texts.items():
            od.write_text(name, text)
    _say("\n".join(result.lines))
    sys.exit(EXIT_FAIL if result.passed is False else EXIT_PASS)


from .shape import shape as _shape  # noqa: E402 - qft shape lives in cli/shape.py (Bokeh imported when run)

cli.add_command(_shape)
from .identify import identify as _identify  # noqa: E402 - qft identify lives in cli/identify.py

cli.add_command(_identify)


def _exit_code(exc: BaseException, debug: bool = False) -> int:
    """Print what ``exc`` means for the user and return the exit code it maps to."""
    from qft.errors import DesignNotFoundError, QFTError

    if isinstance(exc, (KeyboardInterrupt, click.exceptions.Abort)):
        click.echo("interrupted", err=True)
        return EXIT_SIGINT
    if isinstance(exc, click.exceptions.ClickException):
        exc.show()
        return EXIT_BAD_INPUT
    if isinstance(exc, DesignNotFoundError):
        _say(f"no design: {exc}", err=True)
        return EXIT_FAIL
    if isinstance(exc, QFTError):
        _echo_problems(exc)
        return EXIT_BAD_INPUT
    if isinstance(exc, RecursionError):
        click.echo("error: the input is nested too deeply", err=True)
        return EXIT_BAD_INPUT
    if _debug(debug):
        traceback.print_exception(type(exc), exc, exc.__traceback__)
    from qft._version import __version__

    click.echo(f"internal error ({type(exc).__name__}): this is a bug in qft {__version__}; please report it "
               "with the command and spec file (for the traceback: qft --debug <command> ..., or QFT_DEBUG=1)",
               err=True)
    return EXIT_INTERNAL


def run(argv=None) -> int:
    """Run the CLI and return its exit code (never raises, never prints a traceback unless asked)."""
    import signal

    saved = {n: signal.getsignal(n) for n in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        from qft.outdir import install_signal_handlers

        install_signal_handlers()
        rv = cli.main(args=argv, prog_name="qft", standalone_mode=False)
        return rv if isinstance(rv, int) else EXIT_PASS
    except SystemExit as exc:
        code = exc.code
        if code == EXIT_SIGTERM:
            click.echo("terminated", err=True)
        return code if isinstance(code, int) else (EXIT_PASS if code is None else EXIT_FAIL)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except BaseException as exc:   # noqa: BLE001 - the one place every error becomes an exit code
        return _exit_code(exc)
    finally:
        _restore_signals(saved)


def _restore_signals(saved) -> None:
    """Put back the signal handlers ``run`` found (it may be called in-process, e.g. by tests)."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        for signum, handler in saved.items():
            if handler is not None:
                signal.signal(signum, handler)


def main():
    """Console-script entry point."""
    sys.exit(run())


if __name__ == "__main__":
    main()
