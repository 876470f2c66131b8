"""Measured plants (FRD): CSV members, templates by log-frequency interpolation, refusals, coherence, the check."""

import json
import os

import numpy as np
import pytest
import yaml
from conftest import SPECS

import qft
from qft.errors import SpecError
from qft.frd import COHERENCE_WARN, MeasuredResponse, read_frd_csv, write_frd_csv
from qft_cli import main as cli_main

PITCH = os.path.join(SPECS, "pitch.yaml")
#: samples per decade of the CSV files written from known plants
PER_DECADE = 50
#: the interpolation error bound of 50 samples per decade for the pitch plant's one lag (qft/frd.py):
#: h^2/8 max|f''| with h = ln(10)/50: 1.2e-3 dB and 3.8e-3 deg (the double integrator adds nothing)
BOUND_DB, BOUND_DEG = 1.2e-3, 3.8e-3


def _grid(lo, hi, per_decade=PER_DECADE):
    n = int(round(np.log10(hi / lo) * per_decade)) + 1
    return np.geomspace(lo, hi, n)


def _write_members(tmp_path, plant, rows, lo=0.005, hi=1000.0, coherence=None):
    """CSV files of the rows ``rows`` of ``plant`` sampled on a log grid; their names."""
    w = _grid(lo, hi)
    P = plant.freqresp(w)
    names = []
    for i in rows:
        name = f"member{i}.csv"
        write_frd_csv(tmp_path / name, w, P[i], coherence)
        names.append(name)
    return names


def _pitch():
    with open(PITCH) as fh:
        return yaml.safe_load(fh)


def _spec(tmp_path, plant_body, extra=None, name="measured.yaml"):
    data = _pitch()
    data["plant"] = plant_body
    if extra:
        extra(data)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_templates_match_the_sampled_plants_within_the_stated_bound(tmp_path):
    problem = qft.load_spec(PITCH)
    rows = list(range(problem.plant.n_plants))
    names = _write_members(tmp_path, problem.plant, rows)
    measured = qft.load_spec(_spec(tmp_path, {"frd": names}))
    assert measured.plant.n_plants == problem.plant.n_plants and measured.plant.measured_rows == tuple(rows)
    a, b = qft.compute_templates(problem), qft.compute_templates(measured)
    err_db = np.abs(a.mag_db - b.mag_db).max()
    err_deg = np.abs(a.phase_deg - b.phase_deg).max()
    # the design frequencies (0.01 ... 400) fall between samples, so this is the interpolation error
    assert err_db <= BOUND_DB and err_deg <= BOUND_DEG, (err_db, err_deg)
    assert err_db > 1e-6            # really interpolated (not read at a sample)
    # at a measured frequency the member is its data (to rounding)
    m = measured.plant.member_of(3).data
    assert np.allclose(m.response(m.omega[10:20]), problem.plant.freqresp(m.omega[10:20])[3], rtol=1e-12)


def test_bounds_and_design_frequency_check_as_usual(tmp_path):
    problem, design = qft.load(PITCH)
    names = _write_members(tmp_path, problem.plant, range(problem.plant.n_plants))
    mp, _ = qft.load(_spec(tmp_path, {"frd": names}))
    r0, r1 = qft.check_design(problem, design), qft.check_design(mp, design)
    for s0, s1 in zip(r0.specs, r1.specs):
        for a, b in zip(s0.design_frequencies, s1.design_frequencies):
            if a.margin_db is not None and np.isfinite(a.margin_db):
                assert b.margin_db == pytest.approx(a.margin_db, abs=0.01)
    # the dense check on the measured grid finds the same worst case to the interpolation's accuracy
    for s0, s1 in zip(r0.specs, r1.specs):
        assert s1.worst.margin_db == pytest.approx(s0.worst.margin_db, abs=0.05), s0.label
        assert s1.worst.member is not None
    assert r1.passed == r0.passed
    text = r1.to_text()
    assert "holds at its" in text and "measured frequencies" in text
    d = r1.to_dict()
    assert d["measured"][0]["verdict_holds"].startswith("at the ") and d["evidence"]["whole_axis"] is False


def test_mixed_family_keeps_the_parametric_nominal(tmp_path):
    problem = qft.load_spec(PITCH)
    names = _write_members(tmp_path, problem.plant, [5, 9])
    body = _pitch()["plant"]
    body["frd"] = names
    mixed = qft.load_spec(_spec(tmp_path, body))
    n = problem.plant.n_plants
    assert mixed.plant.n_plants == n + 2 and mixed.plant.measured_rows == (n, n + 1)
    t = qft.compute_templates(mixed)
    assert np.array_equal(t.values[:n], qft.compute_templates(problem).values)
    assert np.isnan(t.parameter_values[n:]).all()
    header, rows = t.table()
    assert header[:4] == ["omega", "Iyy", "km", "member"] and rows[n][3] == names[0]
    # without an expression the nominal is the first file, or `nominal:`
    only = qft.load_spec(_spec(tmp_path, {"frd": names, "nominal": names[1]}, name="n.yaml"))
    assert only.plant.label_of(0) == names[1]


def test_csv_reader_messages_name_file_line_and_column(tmp_path):
    f = tmp_path / "bad.csv"
    f.write_text("omega_rad_s,mag_db,phase_deg\n1,0,-10\n2,nan,-20\n2,1,x\n")
    with pytest.raises(SpecError) as e:
        read_frd_csv(f, "bad.csv")
    msgs = e.value.problems
    assert any(m.startswith("bad.csv:3: column 2 (mag_db)") and "NaN" in m for m in msgs)
    assert any(m.startswith("bad.csv:4: column 3 (phase_deg)") for m in msgs)
    assert any(m.startswith("bad.csv:4: column 1 (omega_rad_s)") and "strictly increasing" in m for m in msgs)
    f.write_text("omega,mag,phase\n1,0,0\n")
    with pytest.raises(SpecError, match="bad.csv:1: the header must be exactly omega_rad_s,mag_db,phase_deg"):
        read_frd_csv(f, "bad.csv")
    f.write_text("omega_rad_s,mag_db,phase_deg,coherence\n1,0,0,1.5\n2,0,0,0.5\n")
    with pytest.raises(SpecError, match="column 4 .coherence.: '1.5' is outside"):
        read_frd_csv(f, "bad.csv")


@pytest.mark.parametrize("case, expect", [
    ("band", "plant.frd[0]: the design frequencies 0.01, 0.06, 200, 400 rad/s lie outside the measured band"),
    ("header", "plant.frd[0]: m.csv:1: the header must be exactly"),
    ("nan", "plant.frd[0]: m.csv:3: column 3 (phase_deg): 'nan' is NaN"),
    ("order", "plant.frd[0]: m.csv:4: column 1 (omega_rad_s): 1 rad/s is not above 2"),
    ("missing", "plant.frd[1]: "),
    ("key", "plant.frd[0].poles: unknown key"),
    ("nominal", "plant.nominal: with plant.expression"),
    ("poles", "plant.frd_unstable_poles: expected a non-negative integer"),
])
def test_refusals_exit_2_with_the_key(tmp_path, capsys, case, expect):
    m = tmp_path / "m.csv"
    if case == "band":
        write_frd_csv(m, _grid(0.1, 100.0), 1 / (1j * _grid(0.1, 100.0)) ** 2)
    elif case == "header":
        m.write_text("omega_rad_s;mag_db;phase_deg\n1;0;0\n")
    elif case == "nan":
        m.write_text("omega_rad_s,mag_db,phase_deg\n0.001,0,0\n0.01,0,nan\n")
    elif case == "order":
        m.write_text("omega_rad_s,mag_db,phase_deg\n0.001,0,0\n2,0,0\n1,0,0\n1000,0,0\n")
    else:
        write_frd_csv(m, _grid(0.001, 1000.0), 1 / (1j * _grid(0.001, 1000.0)) ** 2)
    body = {"frd": ["m.csv"]}
    if case == "missing":
        body = {"frd": ["m.csv", "nowhere.csv"]}
    elif case == "key":
        body = {"frd": [{"file": "m.csv", "poles": 1}]}
    elif case == "nominal":
        body = dict(_pitch()["plant"], frd=["m.csv"], nominal="m.csv")
    elif case == "poles":
        body = {"frd": ["m.csv"], "frd_unstable_poles": -1}
    spec = _spec(tmp_path, body)
    assert cli_main.run(["check", spec]) == 2
    err = capsys.readouterr().err
    assert expect in err, err
    assert "Traceback" not in err


def test_low_coherence_warns_at_a_design_frequency(tmp_path):
    problem, design = qft.load(PITCH)
    w = _grid(0.005, 1000.0)
    coh = np.where((w > 3) & (w < 8), 0.6, 0.99)          # low around the design frequency 5 rad/s
    names = _write_members(tmp_path, problem.plant, [0], coherence=coh)
    mp, _ = qft.load(_spec(tmp_path, {"frd": names}))
    assert mp.plant.member_of(0).data.low_coherence([5.0]) == [(5.0, 0.6)]
    report = qft.check_design(mp, design)
    warn = [x for x in report.warnings if "coherence" in x]
    assert len(warn) == 1 and "5 rad/s" in warn[0] and f"< {COHERENCE_WARN:g}" in warn[0]


def _nyquist_case(tmp_path, num, den, controller, poles, lo=1e-3, hi=1e4):
    """A member sampled from num/den, its stated pole count; the check's verdict and the parametric one."""
    from qft.expr import Expression
    from qft.plant import Parameter, Plant
    from qft.spec import Problem

    w = _grid(lo, hi, 100)
    P = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    data = MeasuredResponse.from_response("m", w, P, unstable_poles=poles)
    text = f"({' + '.join(f'{c!r}*s^{len(num) - 1 - k}' for k, c in enumerate(num))})/" \
           f"({' + '.join(f'{c!r}*s^{len(den) - 1 - k}' for k, c in enumerate(den))})"
    model = Plant.from_parameters(Expression.parse(text), [Parameter("k", 1.0, 1.0, 1.0)])
    freqs = np.array([0.1, min(hi, 1.0)])
    specs = qft.load_spec(PITCH).specs[:1]
    design = qft.Design(Expression.parse(controller))
    rm = qft.check_design(Problem("m", Plant.from_systems([data]), freqs, specs), design)
    rp = qft.check_design(Problem("p", model, freqs, specs), design)
    return rm, rp


@pytest.mark.parametrize("num, den, controller, poles", [
    ([1.0], [1.0, 3.0, 2.0, 0.0], "3", 0),             # 1/(s(s+1)(s+2)), K = 3: stable (K < 6)
    ([1.0], [1.0, 3.0, 2.0, 0.0], "10", 0),            # K = 10: unstable
    ([1.0], [1.0, -1.0], "2/(s/100 + 1)", 1),          # 1/(s - 1), C = 2: stable with one open-loop RHP pole
    ([1.0], [1.0, -1.0], "0.5/(s/100 + 1)", 1),        # C = 0.5: unstable
    ([1.0], [12.3e-3 * 0.1, 12.3e-3, 0.0, 0.0], "(0.052*s^2 + 1.3*s + 5.2 + 2.6/s)/(s/300 + 1)^2", 0),   # pitch
])
def test_nyquist_count_on_data_matches_the_parametric_verdict(tmp_path, num, den, controller, poles):
    rm, rp = _nyquist_case(tmp_path, num, den, controller, poles)
    note = rm.measured[0]
    assert note.stability == "checked", note.stability_detail
    assert rm.stability.passed == rp.stability.passed, (note.stability_detail, rp.stability.method)
    assert any("|L| < 1" in a for a in note.assumptions)


def test_a_wrong_pole_count_or_an_unrolled_loop_is_not_decided(tmp_path):
    # 1/(s - 1) with C = 2 is stable; claiming 0 open-loop RHP poles gives Z = -1: not decided, never stable
    rm, _ = _nyquist_case(tmp_path, [1.0], [1.0, -1.0], "2/(s/100 + 1)", 0)
    assert rm.measured[0].stability == "not decided" and not rm.stability.passed
    # a loop that has not rolled off at the top of the band
    rm, _ = _nyquist_case(tmp_path, [1.0], [1.0, 3.0, 2.0, 0.0], "3", 0, hi=0.5)
    assert rm.measured[0].stability == "not decided" and "top of the band" in rm.measured[0].stability_detail


def test_stability_without_the_key_is_assumed_not_checked(tmp_path):
    problem, design = qft.load(PITCH)
    names = _write_members(tmp_path, problem.plant, [0, 1])
    mp, _ = qft.load(_spec(tmp_path, {"frd": [names[0], {"file": names[1], "unstable_poles": 0}]}))
    report = qft.check_design(mp, design)
    a, b = report.measured
    assert a.stability == "assumed" and "assumed, not checked" in a.stability_detail
    assert b.stability == "checked"
    assert any("assumed, not checked" in w for w in report.warnings)
    d = report.to_dict()
    assert d["stability"]["per_plant"][0]["member"] == names[0]


def test_certify_with_a_measured_member_is_inconclusive_exit_1(tmp_path, capsys):
    problem = qft.load_spec(PITCH)
    names = _write_members(tmp_path, problem.plant, [0, 7])

    def loose(data):
        data["specs"] = [{"type": "stability", "weight": 3}]
    spec = _spec(tmp_path, {"frd": names, "frd_unstable_poles": 0}, loose)
    out = tmp_path / "r.json"
    assert cli_main.run(["check", spec]) == 0
    capsys.readouterr()
    assert cli_main.run(["check", spec, "--certify", "--json", str(out)]) == 1
    text = capsys.readouterr().out
    assert "INCONCLUSIVE" in text and "measured" in text
    data = json.loads(out.read_text())
    assert data["certify"]["status"] == "inconclusive" and data["overall_passed"] is False


def test_what_needs_a_model_refuses_with_exit_2(tmp_path, capsys):
    problem = qft.load_spec(PITCH)
    names = _write_members(tmp_path, problem.plant, [0])
    spec = _spec(tmp_path, {"frd": names})
    assert cli_main.run(["check", spec, "--time", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err
    assert "measured frequency response" in err and "Traceback" not in err
    assert not (tmp_path / "t").exists() or not os.listdir(tmp_path / "t")
    from qft.plant import MeasuredPlantError

    p = qft.load_spec(spec).plant
    with pytest.raises(MeasuredPlantError):
        p.rational(0)
    from qft.interop import plant_to_control

    frd = plant_to_control(p, names[0])
    assert np.allclose(frd.frdata.ravel(), p.member_of(0).data.values())


def test_control_frequency_response_data_members():
    import control

    w = _grid(0.01, 100.0)
    G = control.tf([1.0], [1.0, 1.0])
    frd = control.FrequencyResponseData(G(1j * w), w)
    from qft.plant import Plant

    p = Plant.from_systems([G, frd])
    assert p.measured_rows == (1,)
    h = p.freqresp([0.3, 3.0])
    assert np.allclose(h[1], h[0], rtol=2e-3)
    with pytest.raises(SpecError, match="outside the measured band"):
        p.freqresp([1000.0])


def test_certify_mixed_family_certifies_the_box_alone_and_stays_inconclusive(tmp_path, capsys):
    from conftest import GATE

    problem = qft.load_spec(GATE)
    w = _grid(0.001, 1e4)
    write_frd_csv(tmp_path / "hs.csv", w, problem.plant.freqresp(w)[3])
    with open(GATE) as fh:
        data = yaml.safe_load(fh)
    data["plant"].update(frd=["hs.csv"], frd_unstable_poles=0)
    spec = tmp_path / "mixed.yaml"
    spec.write_text(yaml.safe_dump(data))
    assert cli_main.run(["check", str(spec)]) == 0
    capsys.readouterr()
    assert cli_main.run(["check", str(spec), "--certify", "--certify-budget", "20"]) == 1
    out = capsys.readouterr().out
    assert "INCONCLUSIVE" in out and "certified alone" in out and "proved" in out


def test_the_spec_hash_covers_the_measured_data(tmp_path):
    problem = qft.load_spec(PITCH)
    names = _write_members(tmp_path, problem.plant, [0])
    spec = _spec(tmp_path, {"frd": names})
    before = qft.load_spec(spec).sha256
    w = _grid(0.005, 1000.0)
    write_frd_csv(tmp_path / names[0], w, 1.001 * problem.plant.freqresp(w)[0])
    assert qft.load_spec(spec).sha256 != before


def test_nyquist_on_data_agrees_with_closed_loop_roots_on_random_loops():
    """An independent oracle: the closed-loop roots of random rational loops (RHP plant poles, integrators
    in the plant and the controller), sampled at 150 points per decade; undecided cases are allowed (near
    marginal loops, where the data are too sparse), a wrong verdict is not."""
    from qft.check import _controller_poles
    from qft.expr import Expression
    from qft.frd import nyquist_on_data

    rng = np.random.default_rng(7)
    w = np.geomspace(1e-3, 1e5, 1200)
    decided = 0
    for _ in range(80):
        kp, n = int(rng.integers(0, 3)), int(rng.integers(1, 3))
        poles = -rng.uniform(-0.5, 5, n) * rng.choice([1, 1, 1, -1], n)
        poles = np.where(np.abs(poles) < 0.05, -1.0, poles)
        den, num = np.poly(np.r_[poles, np.zeros(kp)]), np.array([rng.uniform(0.2, 20)])
        text = f"{10 ** rng.uniform(-1, 1.5)}*(s/{rng.uniform(0.1, 5)} + 1)/(s/{rng.uniform(20, 200)} + 1)^2"
        C = Expression.parse(text + ("/s" if rng.integers(0, 2) else ""))
        data = MeasuredResponse.from_response("m", w, np.polyval(num, 1j * w) / np.polyval(den, 1j * w),
                                              unstable_poles=int(np.sum(poles > 0)))
        rhp, integ, _ = _controller_poles(C.rational())
        r = nyquist_on_data(data, C.freqresp(w), rhp, integ)
        Cr = C.rational()
        roots = np.roots(np.polyadd(np.polymul(Cr.num, num), np.polymul(Cr.den, den)))
        if r.status != "not decided":
            decided += 1
            assert (r.status == "stable") == bool(roots.real.max() < 0), (poles, kp, str(C), r.detail)
    assert decided >= 70


def test_the_spread_without_a_prefilter_counts_the_measured_members():
    import dataclasses

    problem, design = qft.load(PITCH)
    bare = dataclasses.replace(design, prefilter=None)
    w = _grid(0.005, 1000.0)
    copy = MeasuredResponse.from_response("copy", w, problem.plant.freqresp(w)[5], unstable_poles=0)
    mixed = dataclasses.replace(problem, plant=problem.plant.with_measured([copy]))
    s0 = qft.check_design(problem, bare, whole_axis=False).spec("tracking")
    s1 = qft.check_design(mixed, bare, whole_axis=False).spec("tracking")
    assert s1.worst.kind.startswith("spread")
    assert s1.worst.margin_db == pytest.approx(s0.worst.margin_db, abs=1e-6)    # a copy widens no spread
    other = MeasuredResponse.from_response("wide", w, 3 * problem.plant.freqresp(w)[0], unstable_poles=0)
    wide = dataclasses.replace(problem, plant=problem.plant.with_measured([other]))
    assert qft.check_design(wide, bare, whole_axis=False).spec("tracking").worst.margin_db < s0.worst.margin_db


def test_design_on_a_measured_family_draws_the_nominal_on_its_band(tmp_path):
    """qft design (templates, bounds, check, charts) runs on an FRD family: the chart's loop stays in the band."""
    problem = qft.load_spec(PITCH)
    names = _write_members(tmp_path, problem.plant, [0, 5, 20], lo=0.005, hi=1000.0)
    spec = _spec(tmp_path, {"frd": names, "frd_unstable_poles": 0})
    out = tmp_path / "out"
    code = cli_main.run(["design", spec, "--out", str(out)])
    assert code in (0, 1)                      # a verdict, not a refusal (2) or a crash (3)
    assert (out / "nichols.png").stat().st_size > 10_000
    import matplotlib

    matplotlib.use("Agg")
    from qft.bounds import compute_bounds
    from qft.plotting import plot_nichols

    p, d = qft.load(spec)
    ax = plot_nichols(p, compute_bounds(p, 5.0), d)
    loop_line = [ln for ln in ax.lines if ln.get_label().startswith("nominal loop")]
    assert loop_line, [ln.get_label() for ln in ax.lines]


def test_overflowing_or_odd_numbers_are_refused_with_file_line_column(tmp_path):
    from qft.errors import SpecError
    from qft.frd import read_frd_csv

    for row, col in (("1.0,1e308,0", "column 2 (mag_db)"), ("1.0,0,3.6e17", "column 3 (phase_deg)"),
                     ("2_0,0,0", "column 1 (omega_rad_s)")):
        p = tmp_path / "m.csv"
        p.write_text(f"omega_rad_s,mag_db,phase_deg\n0.5,0,0\n{row}\n")
        with pytest.raises(SpecError) as exc:
            read_frd_csv(p)
        assert f"m.csv:3: {col}" in str(exc.value), str(exc.value)
