"""specs/pitch_5param.yaml: its search structure contains a passing controller (issue 12).

The controller below was found on the 33-plant corner family (2 points per
parameter + the nominal) and passes the full check on all 7777 plants (about
70 s, not run here); this test checks the corner family (the same extremes of
each parameter) and that the values lie in the spec's free ranges.
"""
from __future__ import annotations

from qft.check import check_design
from qft.spec import parse
from qft.yamlsafe import load_yaml

SPEC = "specs/pitch_5param.yaml"
#: zeros (3), notch wn / zeta_zero / zeta_pole, real pole; then the gain
FREE = [10.332, 2.1596, 0.92396, 453.44, 5.569, 0.457, 93.006]
GAIN = 0.5985786944906638


def _corners():
    """The spec on its 2-points-per-parameter grid (+ nominal): 33 plants, the same structure."""
    with open(SPEC) as fh:
        text = fh.read().replace("points: 6", "points: 2")
    return parse(load_yaml(text, SPEC), source=SPEC, text=text)


def test_structure_values_in_range():
    _, design = _corners()
    st = design.controller_structure
    frees = [f for _, _, f in st.free]
    assert len(frees) == len(FREE) and st.auto_gain
    assert all(f.lo <= v <= f.hi for f, v in zip(frees, FREE))


def test_corner_family_passes():
    problem, design = _corners()
    assert problem.plant.n_plants == 33
    expr = design.controller_structure.expression(FREE, GAIN)
    loop = design.with_filters(controller=expr.text).loop()
    report = check_design(problem, loop)
    assert report.passed
