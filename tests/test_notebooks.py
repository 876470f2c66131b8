"""Notebooks execute top to bottom in the suite, render inline figures, and are committed with their outputs."""

import os

import nbformat
import pytest
from conftest import ROOT
from nbclient import NotebookClient

NOTEBOOKS = os.path.join(ROOT, "notebooks")
NAMES = sorted(n for n in os.listdir(NOTEBOOKS) if n.endswith(".ipynb"))


def _outputs(nb):
    return [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]


def _pngs(nb):
    return [o for o in _outputs(nb) if "image/png" in o.get("data", {})]


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_executes_and_renders_figures(name):
    nb = nbformat.read(os.path.join(NOTEBOOKS, name), as_version=4)
    for c in nb.cells:
        if c.cell_type == "code":
            c.outputs = []          # the committed outputs must not count: they are produced again here
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": NOTEBOOKS}}).execute()
    assert not [o for o in _outputs(nb) if o.get("output_type") == "error"]
    assert _pngs(nb), f"{name}: no inline figure rendered"


@pytest.mark.parametrize("name", NAMES)
def test_committed_notebook_holds_its_outputs(name):
    # committed executed: every code cell ran (an execution count), figures inline as small PNGs, no error
    nb = nbformat.read(os.path.join(NOTEBOOKS, name), as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.get("execution_count") for c in code), f"{name}: not executed before committing"
    assert not [o for o in _outputs(nb) if o.get("output_type") == "error"]
    pngs = _pngs(nb)
    assert pngs and all(len(o["data"]["image/png"]) < 400_000 for o in pngs)
    assert not any('matplotlib.use("Agg")' in c.source for c in code)


def test_the_reading_notebook_iterates_to_a_passing_design():
    nb = nbformat.read(os.path.join(NOTEBOOKS, "reading_the_chart.ipynb"), as_version=4)
    text = "".join(o.get("text", "") for o in _outputs(nb) if o.get("output_type") == "stream")
    assert "raise |L0| by 3.61 dB" in text and "admissible gain factors" in text and "verdict: PASS" in text
