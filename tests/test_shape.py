"""qft shape without a browser: element factoring, typed values, the model (edits -> loop -> guidance), save."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

import qft
from qft.check import check_design
from qft.controller import Element
from qft.expr import Expression
from qft.guidance import admissible_gain
from qft.shape.elements import EXPRESSION, ShapeEditError, factor, filter_text, parse_value
from qft.shape.model import CONTROLLER, PREFILTER, ShapeModel

W = np.geomspace(1e-3, 1e4, 97)


@pytest.fixture(scope="module")
def pitch():
    return ShapeModel.from_spec("specs/pitch.yaml")


def fresh(model: ShapeModel) -> ShapeModel:
    """A model with its own history over the module's problem and bounds."""
    return ShapeModel(model.problem, model.base_design, source=model.source, bounds=model.bounds)


def test_factor_eq20_into_elements():
    e = Expression.parse("0.052*s^2 + 1.3*s + 5.2 + 2.6/s")
    elems = factor(e)
    assert [x.kind for x in elems] == ["gain", "integrator", "real_zero", "real_zero", "real_zero"]
    assert elems[0].values == (2.6,)
    rebuilt = Expression.parse(filter_text(elems))
    np.testing.assert_allclose(rebuilt.freqresp(W), e.freqresp(W), rtol=1e-9)


def test_factor_complex_and_kept_whole():
    e = Expression.parse("3*(s^2 + 2*s + 100)/((s + 1)*(s^2/400 + 1))")
    kinds = [x.kind for x in factor(e)]
    assert kinds == ["gain", "complex_zero", "real_pole", "complex_pole"]
    cz = factor(e)[1]
    assert cz.values[0] == pytest.approx(10.0) and cz.values[1] == pytest.approx(0.1)
    np.testing.assert_allclose(Expression.parse(filter_text(factor(e))).freqresp(W), e.freqresp(W), rtol=1e-9)
    # a right-half-plane zero and a dead time have no element form: the expression stays whole
    for text in ("(1 - s/3)/(s + 1)", "exp(-0.1*s)/(s + 1)"):
        (only,) = factor(Expression.parse(text))
        assert only.kind == EXPRESSION and only.values == (text,)


def test_typed_values_go_through_the_whitelist_parser():
    assert parse_value("real_zero", "w", "2*3") == 6.0
    assert parse_value("integrator", "n", "2") == 2
    for kind, field, bad in (("gain", "k", "__import__('os')"), ("real_zero", "w", "s + 1"),
                             ("real_zero", "w", "-4"), ("integrator", "n", "1.5"), ("gain", "k", "0"),
                             ("gain", "k", "1e400"), (EXPRESSION, "text", "open('x')")):
        with pytest.raises(ShapeEditError, match=field):
            parse_value(kind, field, bad)


def test_view_margins_equal_the_checker(pitch):
    """Oracle 1: the checker's design-frequency margins; oracle 2: the printed eq. 20 figure (+3.61 dB at 20)."""
    v = pitch.view()
    report = check_design(pitch.problem, pitch.loop(), whole_axis=False)
    for row, ref in zip(v.rows, report.design_frequencies):
        assert row.omega == ref.omega
        assert row.margin_db == pytest.approx(ref.margin_db, abs=1e-9) or row.margin_db == ref.margin_db == math.inf
        assert row.mag_db == pytest.approx(ref.mag_db, abs=1e-9)
    k20 = list(pitch.problem.frequencies).index(20.0)
    assert v.rows[k20].needed_db == pytest.approx(3.61, abs=0.005)
    assert v.rows[k20].margin_db == pytest.approx(-3.61, abs=0.005)
    assert all(r.needed_db == 0 for j, r in enumerate(v.rows) if j != k20)


def test_needed_db_reaches_the_allowed_edge(pitch):
    m = fresh(pitch)
    k20 = list(m.problem.frequencies).index(20.0)
    need = m.view().rows[k20].needed_db
    m.scale_gain(10 ** (need / 20))
    assert m.view().rows[k20].margin_db >= -1e-6          # on the edge: allowed
    m.undo()
    m.scale_gain(10 ** ((need - 0.05) / 20))
    assert m.view().rows[k20].margin_db < 0


def test_gain_band_is_the_guidance_set(pitch):
    band = pitch.view().gain_band
    ref = admissible_gain(pitch.problem, pitch.loop()).intervals
    assert len(band) == len(ref)
    for (a, b), (c, d) in zip(band, ref):
        assert a == pytest.approx(c, rel=1e-9)
        assert b == pytest.approx(d, rel=1e-9) or b == d == math.inf


def test_stability_flags_agree_with_the_exact_test():
    # P = 1/(s (s + 1) (s + 2)) with C = k: stable for k < 6 (Routh)
    from qft.loop import Design
    from qft.plant import Plant
    from qft.spec import Problem, Spec

    prob = Problem("cubic", Plant.from_parameters(Expression.parse("1/(s*(s + 1)*(s + 2))"), []),
                   np.array([0.5, 1.0]), (Spec("stability", "stability", weight=Expression.parse("1.2")),))
    m = ShapeModel(prob, Design(Expression.parse("5")))
    assert m.view().stable
    assert [(round(a, 6), round(b, 6)) for a, b in m.view().gain_band] == \
        [(round(a, 6), round(b, 6)) for a, b in admissible_gain(prob, m.loop()).intervals]
    m.set_field(CONTROLLER, 0, "k", "7")
    v = m.view()
    assert not v.stable and v.n_unstable == 1 and v.unstable_plants == ({},)
    assert not m.loop().stability(prob.plant).passed          # the exact test agrees


def test_edits_undo_redo(pitch):
    m = fresh(pitch)
    s0 = m.state
    m.set_field(CONTROLLER, 0, "k", "3.1")
    m.add_element(CONTROLLER, "real_zero", 8.0)
    s2 = m.state
    assert m.state.controller[-1] == Element("real_zero", (8.0,))
    assert m.undo() and m.state.controller[0].values == (3.1,) and len(m.state.controller) == 5
    assert m.undo() and m.state == s0 and not m.undo()
    assert m.redo() and m.redo() and m.state == s2 and not m.redo()
    m.undo()
    m.remove_element(CONTROLLER, 4)
    assert not m.can_redo                                     # a new edit drops the redo branch
    # the steps of one slider gesture are one undo step
    before = m.state
    for w in (5.0, 5.5, 6.0):
        m.set_field(CONTROLLER, 3, "w", w, gesture=True)
    assert m.state.controller[3].values == (6.0,)
    assert m.undo() and m.state == before
    m.set_expression(CONTROLLER, "2*(s/6 + 1)^2*(s + 1)/s")
    assert [e.kind for e in m.state.controller] == ["gain", "integrator", "real_zero", "real_zero", "real_zero"]
    assert [e.values[0] for e in m.state.controller] == [2.0, 1, 1.0, 6.0, 6.0]     # the double zero stays clean
    assert m.view().relative_degree == -2
    m.set_realization("double_pole", "300")
    assert m.view().relative_degree == 0
    m.set_realization("none")
    assert m.state.realization is None


def test_bad_edits_leave_the_state_unchanged(pitch):
    m = fresh(pitch)
    s0 = m.state
    bad = [lambda: m.set_field(CONTROLLER, 0, "k", "abc("),
           lambda: m.set_field(CONTROLLER, 9, "k", "1"),
           lambda: m.set_field(CONTROLLER, 2, "zeta", "1"),
           lambda: m.add_element(CONTROLLER, "magic"),
           lambda: m.add_element(CONTROLLER, "gain"),
           lambda: m.set_expression(CONTROLLER, "import os"),
           lambda: m.set_realization("brickwall"),
           # a controller pole on the imaginary axis at a design frequency
           lambda: m.set_expression(CONTROLLER, "1/(s^2/25 + 1)"),
           lambda: m.scale_gain(-1.0)]
    for fn in bad:
        with pytest.raises(ShapeEditError):
            fn()
        assert m.state == s0
    for _ in range(len(m.state.controller) - 1):
        m.remove_element(CONTROLLER, 0)
    with pytest.raises(ShapeEditError, match="last element"):
        m.remove_element(CONTROLLER, 0)


def test_drag_moves_along_the_loop(pitch):
    m = fresh(pitch)
    # the zero at 4.25 rad/s dragged to the loop point at 8 rad/s (nearest grid point of the dense loop)
    w = m.omega_dense
    j = int(np.argmin(np.abs(np.log(w / 8.0))))
    L = complex(m._realized(m.state).freqresp(w[j]) * m.problem.plant.freqresp(w[j])[0, 0])
    ph = float(-np.mod(-np.degrees(np.angle(L)), 360.0))
    m.move_along_loop(CONTROLLER, 3, ph, 20 * math.log10(abs(L)))
    assert m.state.controller[3].values[0] == pytest.approx(w[j])
    # the gain: a vertical drag of +6.02 dB doubles it
    x, y = m.gain_anchor(m.view())
    k0 = m.gain()
    m.move_along_loop(CONTROLLER, 0, x, y + 20 * math.log10(2))
    assert m.gain() == pytest.approx(2 * k0)


def test_save_is_judged_by_qft_check_as_the_page_says(pitch, tmp_path):
    from qft_cli.main import run

    spec = tmp_path / "pitch.yaml"
    shutil.copy("specs/pitch.yaml", spec)
    m = ShapeModel.from_spec(str(spec))
    m.scale_gain(1.7)
    path = m.save(m.save_path("shaped.yaml"))
    assert path == str(tmp_path / "shaped.yaml")
    problem, design = qft.load(path)
    np.testing.assert_allclose(design.controller.freqresp(W), m.loop().controller_response(W), rtol=1e-12)
    assert run(["check", path]) == (0 if m.qft_check().passed else 1)
    for bad in ("../x.yaml", "sub/x.yaml", "x.txt", ".hidden.yaml", ""):
        if bad:
            with pytest.raises(ShapeEditError, match="plain file name"):
                m.save_path(bad)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pitch.yaml", "shaped.yaml"]   # nothing else written


def test_save_passing_design_with_realization(tmp_path):
    from qft_cli.main import run

    m = ShapeModel.from_spec("specs/pitch_handshaped.yaml")
    assert m.state.realization is not None and m.state.realization.wf_rad_s == 300
    path = m.save(str(tmp_path / "hand.yaml"))
    rep = m.qft_check()
    assert rep.passed and run(["check", path]) == 0
    assert m.view().design_frequencies_passed and m.view().stable


def test_synthesized_prefilter_and_auto_structure():
    m = ShapeModel.from_spec("specs/pitch_auto.yaml")
    m.synthesize_prefilter(2, 3)
    F = m.loop().prefilter
    assert abs(complex(F.freqresp(0.0)) - 1) < 1e-9
    d = m.auto_structure()
    st = d.controller_structure
    assert st.auto_gain and len(st.free) == sum(1 for e in m.state.controller if e.kind != "gain"
                                                and e.kind not in ("integrator", "differentiator"))
    m.set_expression(PREFILTER, "")
    assert m.state.prefilter is None and m.loop().prefilter is None


def test_page_document_without_a_browser(pitch):
    pytest.importorskip("bokeh")
    from bokeh.document import Document

    from qft.shape.app import build_document

    page = build_document(Document(), lambda: fresh(pitch))
    page.doc = None                                  # run next-tick work inline
    box = page._pool[CONTROLLER][0][1][0]            # row 0 (the gain), field 0
    box.value = "4.2"                                # what typing in the page does
    assert page.model.gain() == 4.2 and "ok" in page.status.text
    box.value = "4.2*("                              # a bad edit: a message, the state unchanged
    assert "unexpected end" in page.status.text or "error" in page.status.text.lower() or "expected" in page.status.text
    assert page.model.gain() == 4.2 and box.value == "4.2"
    page.run_dense_check()
    assert page.last_verdict == "FAIL" and "dense check" in page.verdict.text
    page.tabs.active = 3
    assert "F(s)" in page.pref_note.text
    page.tabs.active = 2
    assert "envelope" in page.step_note.text


def test_import_qft_does_not_import_bokeh():
    code = "import qft, qft_cli.main, qft.shape, sys; print('bokeh' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_application_and_cli_refusals(tmp_path, capsys):
    """Each session's document is built by the application; a bad spec, port or --out is exit 2."""
    pytest.importorskip("bokeh")
    from qft.shape.server import make_application
    from qft_cli.main import run

    pages: list = []
    doc = make_application("specs/pitch.yaml", pages=pages).create_document()   # what each browser session gets
    assert doc.roots and pages and pages[0].model.problem.plant.n_plants == 37
    assert run(["shape", str(tmp_path / "missing.yaml"), "--no-browser"]) == 2
    assert run(["shape", "specs/pitch.yaml", "--no-browser", "--port", "70000"]) == 2
    assert run(["shape", "specs/pitch_search.yaml", "--no-browser", "--out", "/dev/null"]) == 2
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        assert run(["shape", "specs/pitch.yaml", "--no-browser", "--port", str(taken.getsockname()[1])]) == 2
    err = capsys.readouterr().err
    assert "missing.yaml" in err and "/dev/null" in err and "cannot listen" in err


def _auto_page(pitch, budget_s):
    pytest.importorskip("bokeh")
    from bokeh.document import Document

    from qft.shape.app import build_document

    page = build_document(Document(), lambda: ShapeModel.from_spec("specs/pitch_search.yaml"))
    page.doc = None
    page.auto_budget_s = budget_s
    return page


def test_auto_is_cancellable(pitch):
    page = _auto_page(pitch, 30.0)
    s0 = page.model.state
    page.run_auto()
    page._cancel.set()                     # Cancel pressed: the search stops at its next progress report
    page._worker.join(60)
    assert not page._worker.is_alive()
    assert "cancelled" in page.status.text and page.model.state == s0


@pytest.mark.slow
def test_auto_loads_a_design_as_an_undoable_edit(pitch):
    page = _auto_page(pitch, 8.0)
    s0 = page.model.state
    page.run_auto()
    page._worker.join(120)
    assert "auto: loaded" in page.status.text, page.status.text
    assert page.model.view().design_frequencies_passed
    assert page.model.undo() and page.model.state == s0


@pytest.mark.slow
def test_certify_button_runs_qft_check_and_the_box_certificate():
    pytest.importorskip("bokeh")
    from bokeh.document import Document

    from qft.shape.app import build_document

    page = build_document(Document(), lambda: ShapeModel.from_spec("specs/pitch_handshaped.yaml"))
    page.doc = None
    page.run_certify()
    page._worker.join(120)
    assert "qft check (dense grid and whole axis)" in page.verdict.text and page.last_verdict == "PASS"
    assert "<span id='certificate'>PROVED</span>" in page.verdict.text, page.status.text


def test_step_response_against_scipy():
    """The partial-fraction step (hand case in its doctest) against scipy's state-space step on every plant."""
    from scipy import signal

    from qft.shape.model import step_response

    m = ShapeModel.from_spec("specs/pitch_handshaped.yaml")
    d = m.state.design()
    C, F = d.realized_controller.rational(), d.prefilter.rational()
    t = np.linspace(0, 3, 300)
    for n, dd, _ in m._plant_polys[::6]:
        num = np.convolve(np.convolve(F.num, C.num), n)
        den = np.convolve(F.den, np.polyadd(np.convolve(C.den, dd), np.convolve(C.num, n)))
        np.testing.assert_allclose(step_response(num, den, t), signal.step((num, den), T=t)[1], atol=1e-8)
    # a repeated pole falls back to scipy
    np.testing.assert_allclose(step_response(np.array([1.0]), np.array([1.0, 2.0, 1.0]), t),
                               1 - np.exp(-t) * (1 + t), atol=1e-9)


def test_dense_check_is_the_checkers_report(pitch):
    """The button's report (stability count computed ahead, once per state) equals check_design's own."""
    m = fresh(pitch)
    m.set_field(CONTROLLER, 0, "k", "4.4")
    m.exact_stability()
    assert m.dense_check().to_dict() == check_design(m.problem, m.loop(), whole_axis=False).to_dict()
    m.set_field(CONTROLLER, 0, "k", "0.0001")          # unstable plants: the known verdict is the new state's
    rep = m.dense_check()
    assert rep.to_dict() == check_design(m.problem, m.loop(), whole_axis=False).to_dict()
