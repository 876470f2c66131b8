"""``qft export``: discretize, re-verify every loop form, render every target (nothing written here)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..check import check_design
from ..errors import ExportError
from ..implementation import discrete_loop_in_w, real_omega, w_omega
from ..loop import Design, Loop
from ..report import Report, json_clean
from .discretize import METHODS, discretize, verification
from .loops import SampledDataLoop
from .render import ardupilot_param_text, c_header, export_date, px4_params_text, slug
from .stacks import stack_parameters

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from ..spec import Problem

__all__ = ["ExportResult", "run_export", "summarize", "regressions", "float32_check", "float32_sections", "TARGETS",
           "MAX_RATE_HZ"]

TARGETS = ("yaml", "c", "ardupilot", "px4")
#: Highest loop rate accepted (Hz): far above any flight stack's 8 kHz; above
#: it the state-space sampled-data test is ill-conditioned for slow plants.
MAX_RATE_HZ = 100_000.0


def summarize(report: Report) -> dict:
    """The compact check summary the export YAML records for each loop form.

    Parameters
    ----------
    report : qft.report.Report
        A check report of one loop form.

    Returns
    -------
    dict
        ``passed``, ``controller`` (its description), ``specs`` (per label:
        ``passed``, ``margin_db`` the worst margin and ``design_margin_db``
        the smallest design-frequency margin, in dB), ``stability``
        (``passed``, number of ``unstable`` plants) and
        ``design_frequencies_passed``; JSON-clean values.

    Example
    -------
    >>> import qft
    >>> from qft.check import check_design
    >>> problem, design = qft.load("specs/pitch_handshaped.yaml")
    >>> s = summarize(check_design(problem, design.loop(), 200))
    >>> s["passed"], sorted(s["specs"]), s["stability"]
    (True, ['input_disturbance', 'stability', 'tracking'], {'passed': True, 'unstable': 0})
    """
    return json_clean({"passed": report.passed, "controller": report.controller,
                       "specs": {s.label: {"passed": s.passed, "margin_db": s.worst.margin_db,
                                           "design_margin_db": s.smallest_design_margin_db}
                                 for s in report.specs},
                       "stability": {"passed": report.stability.passed,
                                     "unstable": len(report.stability.unstable_plants)},
                       "design_frequencies_passed": all(d.passed for d in report.design_frequencies)})


def regressions(reference: Report, other: Report) -> list[str]:
    """What ``other`` fails that ``reference`` met (list of strings).

    Parameters
    ----------
    reference : qft.report.Report
        The report of the continuous (realized) loop.
    other : qft.report.Report
        The report of a sampled-data or firmware loop of the same problem
        (specs in the same order).

    Returns
    -------
    list of str
        One entry per spec passed by ``reference`` and failed by ``other``
        (label and worst margins in dB), and ``"closed-loop stability"``
        when only ``reference`` is stable; empty when nothing regressed.

    Example
    -------
    >>> import qft
    >>> from qft.check import check_design
    >>> problem, design = qft.load("specs/pitch_handshaped.yaml")
    >>> rep = check_design(problem, design.loop(), 200)
    >>> regressions(rep, rep)
    []
    """
    out = []
    for a, b in zip(reference.specs, other.specs):
        if a.passed and not b.passed:
            out.append(f"{a.label} (margin {a.worst.margin_db:+.2f} -> {b.worst.margin_db:+.2f} dB)")
    if reference.stability.passed and not other.stability.passed:
        out.append("closed-loop stability")
    return out


def float32_sections(sos: np.ndarray) -> np.ndarray:
    """The sections rounded to float32 with the cascade's DC gain kept (when it is finite and not 0).

    Rounding shifts the DC gain of sections with poles or zeros near ``z = 1``
    (a prefilter with ``F(0) = 1`` loses the corridor that closes at DC).  The
    numerator of the best-conditioned section (largest ``|sum b| / sum |b|``)
    is rescaled by the ratio of the float64 DC gain to the rounded one and
    rounded again; the values returned are exactly representable in float32.
    """
    out = sos.astype(np.float32).astype(float)
    with np.errstate(all="ignore"):
        dens = out[:, 3:].sum(axis=1)
        nums = out[:, :3].sum(axis=1)
        if np.any(dens == 0) or np.any(nums == 0):
            return out                               # an integrator or a zero at DC: nothing to keep
        want = float(np.prod(sos[:, :3].sum(axis=1) / sos[:, 3:].sum(axis=1)))
        if not np.isfinite(want) or want == 0:
            return out
        cond = np.abs(out[:, :3].sum(axis=1)) / np.abs(out[:, :3]).sum(axis=1)
        k = int(np.argmax(cond))
        for _ in range(3):
            got = float(np.prod(out[:, :3].sum(axis=1) / out[:, 3:].sum(axis=1)))
            if not np.isfinite(got) or got == 0 or got == want:
                break
            out[k, :3] = (out[k, :3] * (want / got)).astype(np.float32).astype(float)
        # then the float32 neighbours (+-4 ulps) of that numerator nearest the float64 DC gain
        rest = float(np.prod(np.delete(out[:, :3].sum(axis=1) / out[:, 3:].sum(axis=1), k)))
        grids = []
        for v in out[k, :3].astype(np.float32):
            seq = [v]
            for _ in range(4):
                seq.insert(0, np.nextafter(seq[0], np.float32(-np.inf)))
                seq.append(np.nextafter(seq[-1], np.float32(np.inf)))
            grids.append(np.array(seq, dtype=float))
        g0, g1, g2 = np.meshgrid(*grids, indexing="ij")
        dcs = (g0 + g1 + g2) / out[k, 3:].sum() * rest
        j = np.unravel_index(int(np.argmin(np.abs(dcs - want))), dcs.shape)
        out[k, :3] = [grids[0][j[0]], grids[1][j[1]], grids[2][j[2]]]
    return out


def _w_verification(d, expr, impl, up_to_rad_s: float) -> dict:
    """:func:`verification` for a w-plane design: ``d(e^{j omega T})`` against ``expr(j nu(omega))``."""
    return {**verification(d, expr, up_to_rad_s, omega_map=lambda w: w_omega(w, impl)),
            "compared_with": "the w-plane design at nu = K tan(omega T / 2)"}


def float32_check(problem: Problem, reference: Report, dc, df, points: int) -> dict:
    """The C header's float32 sections re-checked: DC gains and the sampled-data loop with them.

    Returns ``{"record": dict, "lines": [str], "regressions": [str]}``; a
    regression (a spec the float64 sections' loop met and the float32 one
    fails) makes the export fail: the filter is too ill-conditioned for
    float32 in direct form (poles or zeros near ``z = 1``).
    """
    from scipy.signal import sos2tf

    from .discretize import Discrete

    def quantized(d):
        sos = float32_sections(d.sos)
        num, den = sos2tf(sos)
        while num.size > 1 and den.size > 1 and num[-1] == 0 and den[-1] == 0:
            num, den = num[:-1], den[:-1]            # the padding sos2tf adds to both (a common z factor)
        return Discrete(num, den, sos, d.dt)

    def dc_gain(sos):
        with np.errstate(all="ignore"):
            return float(np.prod([row[:3].sum() / row[3:].sum() for row in sos]))

    dq = quantized(dc)
    dfq = quantized(df) if df is not None else None
    impl = problem.implementation
    loop = SampledDataLoop(dq, dfq) if impl is None else discrete_loop_in_w(dq, dfq, impl)
    rep = check_design(problem, loop, points)
    reg = regressions(reference, rep)
    record = {"check": summarize(rep), "regressions": reg}
    lines = [f"float32 header coefficients: sampled-data loop {'PASS' if rep.passed else 'FAIL'}"
             + "".join(f"; {s.label} {s.worst.margin_db:+.2f} dB" for s in rep.specs)]
    if df is not None:
        f64, f32 = dc_gain(df.sos), dc_gain(dfq.sos)  # type: ignore[union-attr]
        record["prefilter_dc_gain"] = {"float64": f64, "float32": f32}
        lines.append(f"  prefilter DC gain {f32:.9g} in float32 ({f64:.9g} in float64)")
    if reg:
        lines.append("  the float32 sections fail what the float64 ones met: ill-conditioned in float32 direct form "
                     "(run the filter in double precision, or at a lower rate)")
    return {"record": json_clean(record), "lines": lines, "regressions": reg}


@dataclass(frozen=True)
class ExportResult:
    """Everything ``qft export`` writes: ``files`` maps file names to text; ``lines`` what it prints.

    ``loops`` holds the loop forms that were checked (``sampled_data`` and one
    per flight stack), ``reports`` their check reports (and ``continuous``).

    Parameters
    ----------
    files : dict of str to str
        File name -> text (export YAML and JSON, C header, ``.param``, ``.params``).
    data : dict
        The export record (the YAML/JSON content): provenance, signals,
        sample rate in Hz, continuous and discrete filters, verification.
    passed : bool
        False when a sampled-data or firmware loop fails a spec (or
        stability) that the continuous design met.
    lines : tuple of str
        What ``qft export`` prints (margins in dB, errors in % and deg).
    loops : dict of str to qft.loop.Loop
        The checked loop forms.
    reports : dict of str to qft.report.Report
        Their reports, and ``continuous``.
    """

    files: dict
    data: dict
    passed: bool
    lines: tuple
    loops: dict
    reports: dict


def run_export(problem: Problem, design: Design, fs_hz: float = 400.0, method: str = "tustin",
               prewarp_rad_s: float | None = None, targets: Sequence[str] = ("yaml", "c"), points: int = 1000,
               spec_name: str | None = None, progress: Callable[[str], Any] | None = None,
               vehicle_id: int = 1) -> ExportResult:
    """Discretize, verify and render every requested target (nothing is written here).

    Raises :class:`ExportError` before anything is rendered when a target
    cannot be produced.  ``passed`` is False when a sampled-data or firmware
    loop fails a spec that the continuous (realized) design met.

    Parameters
    ----------
    problem : qft.spec.Problem
        Plant set, design frequencies (rad/s), specs and (for the flight
        stacks) the vehicle block.
    design : qft.loop.Design
        Controller, prefilter and realization roll-off.
    fs_hz : float
        Loop rate in Hz, in (0, :data:`MAX_RATE_HZ`].
    method : str
        Discretization method (:data:`qft.export.discretize.METHODS`).
    prewarp_rad_s : float, optional
        Tustin prewarp frequency in rad/s.
    targets : sequence of str
        Any of :data:`TARGETS`.
    points : int
        Dense-grid points of every check.
    spec_name : str, optional
        Base of the file names; default the slug of ``problem.name``.
    progress : callable, optional
        Called with the name of each step as it starts.
    vehicle_id : int
        The QGroundControl vehicle id of a PX4 ``.params`` file (1 to 255).

    Returns
    -------
    ExportResult
        Rendered files, export record, verdict, printed lines, loops and
        reports.

    Raises
    ------
    qft.errors.ExportError
        For an unknown target or method, a rate out of range, no controller,
        or a target that cannot be produced.

    Example
    -------
    >>> import qft
    >>> problem, design = qft.load("specs/pitch_handshaped.yaml")
    >>> r = run_export(problem, design, 400.0, targets=("c",), points=200)
    >>> r.passed, sorted(r.reports), r.lines[1]
    (True, ['continuous', 'sampled_data'], 'sampled-data loop at 400 Hz (tustin): PASS')
    """
    from .. import __version__

    tick = progress or (lambda label: None)
    bad = [t for t in targets if t not in TARGETS]
    if bad:
        raise ExportError(f"--target: unknown {', '.join(bad)}; valid targets: {', '.join(TARGETS)}")
    if design.stack is not None:
        # the design is the stack's own parameters: its file and the check of the loop they set
        from ..stack.export import stack_export

        if method != "tustin" or prewarp_rad_s is not None:
            raise ExportError(f"{'--method' if method != 'tustin' else '--prewarp'}: a stack design is the "
                              f"{design.stack.name} cascade itself, discretized as the firmware runs it; "
                              "--method and --prewarp apply to a continuous controller only")

        tick(f"check {design.stack.name}")
        files, data, passed, lines, loop, report = stack_export(
            problem, design.stack, fs_hz, targets, points, spec_name or slug(problem.name), vehicle_id,
            problem.source, __version__, export_date())
        return ExportResult(files, data, passed, tuple(lines), {design.stack.name: loop},
                            {design.stack.name: report})
    if design.controller is None:
        raise ExportError("controller: no controller to export")
    impl = problem.implementation
    if impl is not None:
        # the design was made for this implementation: its rate, Tustin and prewarp are the design's
        if fs_hz != impl.rate_hz:
            raise ExportError(f"--rate: the design is for implementation.rate_hz = {impl.rate_hz:g} Hz, not "
                              f"{fs_hz:g} Hz (change the spec's implementation block and design again)")
        if method != "tustin":
            raise ExportError(f"--method: the w-plane design is exact for tustin only, got {method!r}")
        if prewarp_rad_s is not None and prewarp_rad_s != impl.prewarp_rad_s:
            raise ExportError(f"--prewarp: the design is for implementation.prewarp_rad_s = {impl.prewarp_rad_s}")
        prewarp_rad_s = impl.prewarp_rad_s
        fw_targets = [t for t in targets if t in ("ardupilot", "px4")]
        if fw_targets:
            raise ExportError(f"--target {','.join(fw_targets)}: a continuous design with an implementation block is "
                              "exported as a discrete filter (yaml, c); for a flight stack's own cascade use a "
                              "stack: spec")
    if method not in METHODS:
        raise ExportError(f"--method: expected one of {', '.join(METHODS)}, got {method!r}")
    if isinstance(fs_hz, bool) or not (isinstance(fs_hz, (int, float)) and math.isfinite(fs_hz)
                                       and 0 < fs_hz <= MAX_RATE_HZ):
        raise ExportError(f"--rate must be a finite rate in (0, {MAX_RATE_HZ:g}] Hz, got {fs_hz!r}")
    nyquist = math.pi * fs_hz
    realized = design.realized_controller
    name = spec_name or slug(problem.name)
    # refuse early: every target must be producible before anything is computed at length
    stack = {t: stack_parameters(problem, design, t, fs_hz) for t in ("ardupilot", "px4") if t in targets}
    tick("discretize")
    # the type checker cannot see it: design.controller is not None (checked above), so neither is realized
    dc = discretize(realized, fs_hz, method, prewarp_rad_s)  # type: ignore[arg-type]
    df = discretize(design.prefilter, fs_hz, method, prewarp_rad_s) if design.prefilter is not None else None
    freqs = problem.frequencies if impl is None else real_omega(problem.frequencies, impl)
    below = freqs[freqs < nyquist]
    up_to = float(below.max()) if below.size else 0.5 * nyquist
    if impl is None:
        ver = {"controller": verification(dc, realized, up_to)}  # type: ignore[arg-type]
        if df is not None:
            ver["prefilter"] = verification(df, design.prefilter, up_to)  # type: ignore[arg-type]
    else:
        # the design is C(w): the discrete filter must be it on the unit circle, Cd(e^{j w T}) = C(j nu)
        ver = {"controller": _w_verification(dc, realized, impl, up_to)}
        if df is not None:
            ver["prefilter"] = _w_verification(df, design.prefilter, impl, up_to)

    tick("check continuous")
    if impl is not None:
        # the design's own check is already the exact discrete loop (w-plane); "continuous" is the same
        # controller unsampled, for comparison only
        assert problem.continuous is not None
        cont = check_design(problem.continuous, design.loop(), points)
        tick("check sampled-data")
        sampled_loop: Loop = discrete_loop_in_w(dc, df, impl)
    else:
        cont = check_design(problem, design.loop(), points)
        tick("check sampled-data")
        sampled_loop = SampledDataLoop(dc, df)
    disc = check_design(problem, sampled_loop, points)
    loops: dict[str, Loop] = {"sampled_data": sampled_loop}
    reports = {"continuous": cont, "sampled_data": disc}
    checks = {"continuous": summarize(cont), "sampled_data": summarize(disc)}
    # with an implementation the discrete loop is the design's own verdict (the unsampled one may fail)
    failures = {"sampled_data": [] if impl is not None else regressions(cont, disc)}
    how = f"exact: {impl.describe()}" if impl is not None else method
    lines = [f"continuous (realized) design{' (unsampled, for comparison)' if impl else ''}: "
             f"{'PASS' if cont.passed else 'FAIL'}",
             f"sampled-data loop at {fs_hz:g} Hz ({how}): {'PASS' if disc.passed else 'FAIL'}",
             f"  controller error up to {up_to:g} rad/s: gain {ver['controller']['max_gain_error_pct']:.3f} %, "
             f"phase {ver['controller']['max_phase_error_deg']:.3f} deg"]
    if df is not None:
        lines.append(f"  prefilter error up to {up_to:g} rad/s: gain {ver['prefilter']['max_gain_error_pct']:.3f} %, "
                     f"phase {ver['prefilter']['max_phase_error_deg']:.3f} deg")
    for s_c, s_d in zip(cont.specs, disc.specs):
        lines.append(f"  {s_c.label:<20} margin {s_c.worst.margin_db:+.2f} dB continuous, "
                     f"{s_d.worst.margin_db:+.2f} dB sampled-data")

    v = problem.vehicle
    torque_limit = v.torque_full_scale_nm if v is not None else None
    files = {}
    fw = {}
    from ..stack.export import _axis_rows, feedback_noise_rms

    for t, (cas, sspec, fd_hz) in stack.items():
        tick(f"check {t}")
        fw_loop = sspec.loop()
        rep = check_design(problem, fw_loop, points)
        loops[t], reports[t] = fw_loop, rep
        rows = _axis_rows(sspec)
        rms = feedback_noise_rms(problem, fw_loop)
        fw[t] = {"parameters": dict(rows), "release": sspec.release, "assumptions": list(fw_loop.assumptions),
                 "cascade_torque_units": cas.__dict__, "check": summarize(rep), "command_rms_from_gyro_noise": rms}
        failures[t] = regressions(cont, rep)
        lines.append(f"{t} firmware loop ({sspec.release}, {fs_hz:g} Hz): {'PASS' if rep.passed else 'FAIL'}"
                     + "".join(f"; {s.label} {s.worst.margin_db:+.2f} dB" for s in rep.specs))
        form = ("(s + Ka)(Kd s^2 + Kp s + Ki)/s" if t == "ardupilot" else "(s + Ka)(Kp + Ki/s) + Kd s^2")
        notes = [f"Firmware: {sspec.release}.",
                 f"Design: C(s) = {design.controller}  (torque N m per rad of {v.axis} error)",  # type: ignore[union-attr]
                 f"Exact factorization C(s) = {form} with Ka = {cas.Ka:.9g} 1/s,",
                 f"  Kp = {cas.Kp:.9g}, Ki = {cas.Ki:.9g}, Kd = {cas.Kd:.9g} (N m per rad/s, per rad, per rad/s^2),",
                 f"  divided by the torque of a unit command, {fw_loop.torque_per_unit_nm:.6g} N m for this stack's "
                 f"mixer ({v.frame} frame).",  # type: ignore[union-attr]
                 f"D-term filter {fd_hz:.6g} Hz from the realization roll-off; every other parameter is the stack's "
                 "shipped default, and the file writes every parameter the loop model depends on (pitch and roll "
                 "alike; yaw at the defaults).",
                 *[f"Assumption: {a}." for a in fw_loop.assumptions[1:]],
                 f"The prefilter F(s) = {design.prefilter} is not a parameter of this stack: apply it to the attitude "
                 "setpoint (it is in the C header); the check below includes the stack's own setpoint path.",
                 f"Firmware-loop check (gyro and D filters, loop rate, D path, setpoint path, mixer): "
                 f"{'PASS' if rep.passed else 'FAIL'}" + "".join(f"; {s.label} {s.worst.margin_db:+.2f} dB"
                                                                 for s in rep.specs) + "."]
        if t == "ardupilot":
            files[f"{name}.param"] = ardupilot_param_text(problem.name, rows, notes)
        else:
            files[f"{name}.params"] = px4_params_text(problem.name, rows, notes, vehicle_id, ("IMU_GYRO_RATEMAX",))

    data = {
        "qft_export": 1,
        "provenance": {"toolkit": f"qft {__version__}",
                       "spec": os.path.basename(problem.source) if problem.source else None,
                       "spec_sha256": problem.sha256,
                       "date_utc": export_date()},
        "signals": {"controller_input": f"{v.axis if v else 'attitude'} error e = F(r) - y, rad",
                    "controller_output": "torque command, N m",
                    "sign_convention": "negative feedback: u = C e, e = F r - y; positive u raises y",
                    "prefilter": "F acts on the reference r only"},
        "sample_rate_hz": float(fs_hz), "method": method, "prewarp_rad_s": prewarp_rad_s,
        "continuous": {"controller": str(design.controller),
                       "prefilter": None if design.prefilter is None else str(design.prefilter),
                       "realization": None if design.realization is None else design.realization.to_dict(),
                       "realized_controller": str(realized)},
        "discrete": {"controller": dc.to_dict(), "prefilter": None if df is None else df.to_dict()},
        "verification": {"frequency_response": ver, "checks": checks,
                         "firmware": {t: {"check": f["check"], "parameters": f["parameters"]} for t, f in fw.items()},
                         "regressions": failures},
        "limits": {"torque_max_nm": torque_limit,
                   "note": "full-scale torque of the vehicle block" if torque_limit else "no vehicle block"},
    }
    if impl is not None:
        data["implementation"] = {**impl.to_dict(), "design": "w-plane: the discrete loop is the design's own"}
    if "c" in targets:
        # the header's float32 coefficients: the sampled-data verdict and the DC gains recomputed with them
        q = float32_check(problem, disc if impl is not None else cont, dc, df, points)
        data["verification"]["float32"] = q["record"]
        lines.extend(q["lines"])
        # float32 sections that lose a verdict the float64 ones keep: the header is written in double
        # (its float64 sections are the ones checked above), never shipped in float32
        c_type = "double" if q["regressions"] else "float"
        data["verification"]["float32"]["c_type"] = c_type
        if q["regressions"]:
            lines.append("  the C header is written in double precision (CMSIS-DSP arm_biquad_cascade_df2T_f64): "
                         "its float64 sections keep every verdict above")
    if "yaml" in targets:
        import json

        import yaml

        files[f"{name}.qftexport.yaml"] = yaml.safe_dump(data, sort_keys=False, width=100)
        files[f"{name}.qftexport.json"] = json.dumps(data, indent=2, allow_nan=False) + "\n"
    if "c" in targets:
        from scipy.signal import sosfilt

        rng = np.random.default_rng(20161)
        x = np.round(rng.uniform(-0.1, 0.1, 240), 6)
        from dataclasses import replace as _replace

        if c_type == "float":
            dch = _replace(dc, sos=float32_sections(dc.sos))
            dfh = None if df is None else _replace(df, sos=float32_sections(df.sos))
        else:
            dch, dfh = dc, df
        files[f"{name}_qft.h"] = c_header(name, problem.name, fs_hz, dch, dfh, torque_limit, x, sosfilt(dc.sos, x),
                                          None if df is None else sosfilt(df.sos, x), ctype=c_type)
    passed = (disc.passed if impl is not None else cont.passed) and not any(failures.values())
    if any(failures.values()):
        lines.append("export FAILS: " + "; ".join(f"{k}: {', '.join(v)}" for k, v in failures.items() if v)
                     + " (the continuous design met these)")
    if impl is not None and not disc.passed:
        lines.append("export FAILS: the sampled-data design itself fails its specs: " + "; ".join(disc.failures()))
    elif impl is None and not cont.passed:
        lines.append("export FAILS: the continuous (realized) design itself fails its specs: "
                     + "; ".join(cont.failures()))
    return ExportResult(files, data, passed, tuple(lines), loops, reports)
