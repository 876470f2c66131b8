"""Automatic design on measured (FRD) families: the search's stability screen is the checker's Nyquist count.

Oracles: the checker's own verdict on the same loops (``qft check``: the Nyquist count on the data
under its stated assumptions) and, for the shipped design from identified data, the parametric
family the data came from (a different, larger uncertainty: its failure is the expected result).
"""

from __future__ import annotations

import pytest
import yaml
from conftest import SPECS

import qft
from qft.check import check_design
from qft.shaping import _Problem

MEASURED_AUTO = f"{SPECS}/pitch_measured_auto.yaml"


def test_the_search_stability_screen_equals_the_checker_on_measured_members():
    problem, design = qft.load(MEASURED_AUTO)
    pre = _Problem(problem, dense=False)
    assert pre.measured and pre.Np.shape[0] == 0
    C = design.loop().controller.rational()
    verdicts = []
    for k in (0.05, 0.3, 1.0, 3.0, 30.0, 300.0):
        ours = pre.stable(k * C.num, C.den)
        loop = design.with_filters(controller=f"{k!r}*({design.loop().controller})").loop()
        rep = check_design(problem, loop, points=200, whole_axis=False)
        assert ours == rep.stability.passed, k
        verdicts.append(ours)
    assert True in verdicts and False in verdicts            # both outcomes occur: the comparison can fail


def test_the_shipped_design_from_data_passes_on_the_data_and_its_parametric_check_is_what_it_is():
    problem, design = qft.load(MEASURED_AUTO)
    assert check_design(problem, design.loop(), points=300).passed
    with open(MEASURED_AUTO) as fh:
        data = yaml.safe_load(fh)
    with open(f"{SPECS}/pitch.yaml") as fh:
        data["plant"] = yaml.safe_load(fh)["plant"]
    from qft.spec import parse

    param, pdesign = parse(data)
    rep = check_design(param, pdesign.loop(), points=300)
    stab = next(s for s in rep.specs if s.type == "stability")
    # the data varied the inertia only: the km corner of the parametric box misses the margin
    assert not stab.passed and -0.5 < stab.worst.margin_db < -0.2
    assert stab.worst.parameters == pytest.approx({"Iyy": 0.015375, "km": 0.125})
    assert rep.stability.passed


@pytest.mark.slow
def test_auto_design_on_measured_members_finds_a_passing_design(tmp_path):
    from qft_cli.main import run

    spec = tmp_path / "s.yaml"
    import pathlib

    text = pathlib.Path(f"{SPECS}/pitch_measured_search.yaml").read_text().replace("data/", f"{SPECS}/data/")
    spec.write_text(text)
    out = tmp_path / "o"
    code = run(["design", str(spec), "--auto", "--out", str(out), "--time-budget", "40"])
    assert code == 0
    problem, design = qft.load(str(out / "design.yaml"))
    assert check_design(problem, design.loop(), points=300).passed
