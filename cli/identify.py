"""``qft identify``: a plant's frequency response from a closed-loop chirp log, as an FRD member CSV."""

from __future__ import annotations

import math
import os

import click

__all__ = ["identify"]


def _band(ctx, param, value):
    if value is None:
        return None
    lo, hi = value
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise click.BadParameter(f"expected 0 < LO < HI (rad/s), got {lo!r} {hi!r}", param_hint="--band")
    return (float(lo), float(hi))


def _unit_interval(ctx, param, value):
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise click.BadParameter(f"must be a number in [0, 1], got {value!r}", param_hint="--min-coherence")
    return value


def _positive(name):
    def check(ctx, param, value):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise click.BadParameter(f"must be a finite number > 0, got {value!r}", param_hint=name)
        return value
    return check


@click.command()
@click.argument("log", type=click.Path(dir_okay=False))
@click.option("--axis", type=click.Choice(["pitch", "roll"]), default="pitch", show_default=True,
              help="The excited axis (a CSV holds one axis).")
@click.option("--out", "out", type=click.Path(dir_okay=False), required=True, metavar="FILE",
              help="The identified plant: a measured-plant (FRD) member CSV (omega_rad_s,mag_db,phase_deg,coherence); "
                   "the Bode figure goes next to it (FILE with .png).")
@click.option("--format", "fmt", type=click.Choice(["csv", "dataflash", "ulog"]), default=None,
              help="Log format (default by extension: .csv, .bin/.log DataFlash, .ulg ulog).")
@click.option("--output", type=click.Choice(["angle", "rate"]), default="angle", show_default=True,
              help="The plant's output: angle (qft's torque -> angle plant) or rate.")
@click.option("--measured", type=click.Choice(["rate", "angle"]), default=None,
              help="Signal to estimate from (default the rate, when the log has one).")
@click.option("--band", nargs=2, type=float, default=None, metavar="LO HI", callback=_band,
              help="Frequency band in rad/s (default the log's chirp settings or the injection's zero crossings).")
@click.option("--min-coherence", "min_coherence", type=float, default=0.9, show_default=True,
              callback=_unit_interval, help="Points whose coherence (either leg) is below it are left out.")
@click.option("--actuator-scale", "actuator_scale", type=float, default=1.0, show_default=True,
              callback=_positive("--actuator-scale"),
              help="N m per unit of the log's actuator command (ArduPilot RATE.POut and PX4 torque setpoints are "
                   "normalized: give the full-scale torque).")
@click.option("--hold", "hold_s", type=float, default=None, metavar="S",
              help="Zero-order hold to divide out, s (default the log's sample period; 0 for none).")
def identify(log, axis, out, fmt, output, measured, band, min_coherence, actuator_scale, hold_s):
    """Identify the plant from a closed-loop chirp log: P = G_yr / G_ur (Welch), with coherence.

    Writes FILE (the FRD member CSV: the points with coherence >= --min-coherence) and FILE's .png
    (Bode and coherence); prints the band and the number of coherent points.
    """
    from qft.errors import SpecError
    from qft.identify.plotting import plot_estimate
    from qft.identify.run import identify as run_identify
    from qft.io import csv_text
    from qft.outdir import atomic_path, check_distinct, check_output_file, write_file_atomic

    from .main import _say

    if hold_s is not None and not (math.isfinite(hold_s) and hold_s >= 0):
        raise click.BadParameter(f"must be a finite number >= 0, got {hold_s!r}", param_hint="--hold")
    png = os.path.splitext(out)[0] + ".png"
    if os.path.abspath(png) == os.path.abspath(out):
        raise SpecError(f"--out: {out!r} ends in .png; the CSV and its figure need different names")
    check_output_file(out, option="--out")
    check_output_file(png, option="--out (its .png)")
    check_distinct({"--out": out, "--out (its .png)": png}, inputs=(log,))
    result = run_identify(log, axis, fmt, output, measured, band, min_coherence, actuator_scale, hold_s)
    fig = plot_estimate(result.estimate, min_coherence)
    with atomic_path(png, option="--out (its .png)") as tmp:
        fig.savefig(tmp, format="png")
    write_file_atomic(out, csv_text(result.header, result.rows), option="--out")
    _say("\n".join(result.lines))
    _say(f"wrote {len(result.rows)} points to {out}, the figure to {png}")
