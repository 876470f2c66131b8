"""The runnable examples in the docstrings of the guidance, chart-geometry and report modules run."""

import doctest
import importlib
import os

import pytest
from conftest import ROOT

FAST = ["qft.guidance", "qft.chartgeom", "qft.report", "qft.pipeline", "qft.timedomain", "qft.autodesign"]
SLOW = ["qft.plotting"]


def _run(name, monkeypatch):
    monkeypatch.chdir(ROOT)                     # the examples name specs/... relative to the repository
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS, report=True)
    assert result.attempted > 0 and result.failed == 0, name


@pytest.mark.parametrize("name", FAST)
def test_examples(name, monkeypatch):
    _run(name, monkeypatch)


@pytest.mark.slow
@pytest.mark.parametrize("name", SLOW)
def test_plotting_examples(name, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    _run(name, monkeypatch)


def test_the_list_is_complete():
    # every module named here exists (a rename must not silently drop its examples)
    for name in FAST + SLOW:
        assert os.path.exists(os.path.join(ROOT, *name.split(".")) + ".py")
