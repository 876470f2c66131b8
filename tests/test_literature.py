"""The QFTbx literature benchmark set (benchmarks/literature/): specs load, QFTbx's designs pass.

Oracles: QFTbx's own verdict recorded in each of its files (the worst excess over the specs at
the design frequencies), recomputed here from the plant responses by
``bench_literature.design_frequency_excess``; a hand-computed closed loop (the unstable plant
with a static gain); and qft's checker (bounds at the design frequencies, then the dense grid and
the whole axis), whose verdicts on QFTbx's designs are pinned below with their margins.
"""

import math
import os
import sys

import pytest
import yaml

from qft.check import check_design
from qft.expr import Expression
from qft.spec import load

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))

import bench_literature as bl  # noqa: E402

PROBLEMS = {p.name: p for p in bl.problems()}
with open(bl.RESULTS, encoding="utf-8") as _fh:
    RESULTS = yaml.safe_load(_fh)["problems"]

#: Problems whose qft design-frequency check is cheap (< 0.5 s each): the fast test runs these.
FAST_CHECK = ["dcm-ka-w5", "dcm-ka-w8", "dcm-AC", "dcm-T33", "msf", "unstable", "toolbox-2-extended",
              "dcm-ka-w5-extended", "dcm-ka-w8-extended", "dcm-AC-extended", "msf-extended"]

#: qft's dense and whole-axis verdict on QFTbx's design: (passed, worst margin dB, at rad/s).
#: Measured with check_design(points=1000); QFTbx's README gives the same excesses on its grid of
#: 1001 frequencies where it reports them (toolbox-2 +2.9 dB at 217, dcm-k +10.7 dB at 262,
#: dcm-ka-w8 +2.7 dB at 164, dcm-AC +2.6 dB at 155, msf +3.8 dB at 95.5, maglev-lower +39.6 dB at
#: 92.9, unstable +0.05 dB at 2.14, dcm-hs72 tracking +0.49 dB at 81, acc90 met by 0.30 dB); the
#: undamped resonances (toolbox-1 at 57.7, acc90-toolbox at 0.15, maglev-upper at 850 rad/s) peak
#: higher in qft's refined grid and whole-axis certificate than on QFTbx's fixed grid.
DENSE = {
    "toolbox-1": (False, -48.505, 57.32), "toolbox-2": (False, -2.869, 216.6), "acc90": (True, 0.302, 4.452),
    "acc90-toolbox": (False, -80.014, 0.1506), "dcm-k": (False, -10.665, 261.6),
    "dcm-ka-w5": (False, -2.869, 216.6), "dcm-ka-w8": (False, -2.720, 163.2), "dcm-AC": (False, -2.574, 156.0),
    "dcm-T33": (True, 0.0, 60.0), "dcm-hs72": (False, -0.487, 81.95), "msf": (False, -3.845, 96.12),
    "maglev-lower": (False, -40.416, 92.47), "maglev-upper": (False, -131.404, 885.0),
    "fopdt": (False, -0.221, 6.486), "unstable": (False, -0.049, 2.141),
    "toolbox-2-extended": (False, -0.444, 20.58), "acc90-extended": (True, 0.967, 1.496),
    "acc90-toolbox-extended": (False, -0.004, 0.1758), "dcm-k-extended": (False, -0.434, 20.39),
    "dcm-ka-w5-extended": (False, -0.442, 20.56), "dcm-ka-w8-extended": (False, -0.567, 20.08),
    "dcm-AC-extended": (False, -0.937, 18.83), "msf-extended": (True, 0.0, 0.01),
    "maglev-lower-extended": (True, 0.0, 0.1), "maglev-upper-extended": (False, -0.0, 15.12),
    "fopdt-extended": (False, -0.204, 6.47), "unstable-extended": (False, -0.0, 2.145),
}


def _published(name):
    problem, design = load(PROBLEMS[name].spec)
    return problem, design.with_filters(controller=bl.controller_text(PROBLEMS[name].qftbx_controller))


def test_the_set_is_complete():
    files = {f[:-5] for f in os.listdir(bl.LITERATURE) if f.endswith(".yaml") and f != "qftbx_results.yaml"}
    assert files == set(PROBLEMS) == set(DENSE)
    assert len(files) == 27        # 15 problems and 12 extended variants (dcm-T33-extended: see README)


@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_spec_loads_with_qftbx_structure(name):
    problem, design = load(PROBLEMS[name].spec)
    res = RESULTS[name]
    # QFTbx's sweep, plus qft's nominal when it is off the grid (msf's 20.32, 18.3, 7.2)
    extra = 1 if name.startswith("msf") else 0
    assert problem.plant.n_plants == res["qftbx_check"]["family_members"] + extra
    st = design.controller_structure
    assert st is not None and st.auto_gain
    kinds = [e.kind for e in st.elements]
    assert kinds.count("real_zero") == len(res["zpk"]["zeros"])
    assert kinds.count("real_pole") == len(res["zpk"]["poles"])
    assert len(st.free) == len(res["zpk"]["zeros"]) + len(res["zpk"]["poles"])


@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_published_elements_are_qftbx_zpk(name):
    """gain * prod(s/z + 1)/prod(s/p + 1) is k prod(s + z)/prod(s + p): same k, same response."""
    res = RESULTS[name]
    els = PROBLEMS[name].qftbx_controller
    assert bl.zpk_gain(els) == pytest.approx(res["qftbx_gain"], rel=1e-12)
    zpk = repr(res["qftbx_gain"]) + "".join(f"*(s + {z!r})" for z in res["zpk"]["zeros"])
    if res["zpk"]["poles"]:
        zpk += "/(" + "*".join(f"(s + {p!r})" for p in res["zpk"]["poles"]) + ")"
    omega = [0.01, 1.0, 100.0]
    a = Expression.parse(bl.controller_text(els)).freqresp(omega)
    b = Expression.parse(zpk).freqresp(omega)
    assert abs(a - b).max() <= 1e-9 * abs(b).max()


@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_oracle_reproduces_qftbx_verdict(name):
    """QFTbx's design meets every spec at the design frequencies, by what QFTbx's file says.

    QFTbx's designs sit on a bound (excess ~ -1e-12 dB) unless the gain is on the floor of its
    box (acc90, maglev-lower): the recomputed worst excess equals the recorded one to 1e-6 dB.
    """
    problem, design = _published(name)
    rows = bl.design_frequency_excess(problem, design.require_controller())
    worst = max(r["excess_db"] for r in rows)
    assert worst <= 1e-9
    assert worst == pytest.approx(RESULTS[name]["qftbx_check"]["worst_excess_db"], abs=1e-6)


def test_oracle_hand_computed_unstable_plant():
    """k (s + a)/(s (s - 2.5)) with C = 5.18 at w = 2, k = a = 1: |T| = |N| / |D + N| by hand.

    N = 5.18 (1 + 2j), D = 2j (2j - 2.5) = -4 - 5j: |T| = 5.18 sqrt(5) / |1.18 + 5.36j| = 2.1104,
    0.043 dB over 2.1 -- the excess QFTbx's README reports for Tharewal's 5.18.
    """
    problem, _ = load(PROBLEMS["unstable"].spec)
    rows = bl.design_frequency_excess(problem, Expression.parse("5.18"))
    at2 = [r for r in rows if r["omega"] == 2.0]
    t = 5.18 * math.sqrt(5) / abs(complex(1.18, 5.36))
    assert at2[0]["bound_db"] == pytest.approx(20 * math.log10(2.1), abs=1e-12)
    assert at2[0]["value_db"] >= 20 * math.log10(t) - 1e-12     # k = a = 1 is one plant of the grid
    assert at2[0]["value_db"] == pytest.approx(20 * math.log10(t), abs=1e-9)
    assert at2[0]["excess_db"] == pytest.approx(0.0427, abs=5e-4)
    assert max(r["excess_db"] for r in rows) == at2[0]["excess_db"]


def _design_frequency_check(name):
    problem, design = _published(name)
    report = check_design(problem, design, points=10, whole_axis=False)
    assert all(s.bounds_passed for s in report.specs), [s.label for s in report.specs if not s.bounds_passed]
    assert report.smallest_design_margin_db >= -1e-9
    assert report.stability.passed and not report.stability.unstable_plants
    # qft's high-frequency gain lim s^r C(s) is QFTbx's k: the quantity the benchmark compares
    assert report.hf_gain == pytest.approx(RESULTS[name]["qftbx_gain"], rel=1e-9)


@pytest.mark.parametrize("name", FAST_CHECK)
def test_qft_checker_passes_qftbx_design_at_design_frequencies(name):
    _design_frequency_check(name)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(set(PROBLEMS) - set(FAST_CHECK)))
def test_qft_checker_passes_qftbx_design_at_design_frequencies_slow(name):
    _design_frequency_check(name)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_qft_dense_verdict_on_qftbx_design(name):
    """Beyond the design frequencies QFTbx's designs fail where QFTbx's README says they do."""
    r = bl.check_published(name)
    passed, margin, omega = DENSE[name]
    assert r["design_passed"] and r["stable"]
    assert r["dense_passed"] is passed
    assert r["dense_margin_db"] == pytest.approx(margin, abs=0.01)
    assert r["dense_omega"] == pytest.approx(omega, rel=0.02)
