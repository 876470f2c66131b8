import os
import sys

import matplotlib
import yaml

matplotlib.use("Agg")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SPECS = os.path.join(ROOT, "specs")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
GATE = os.path.join(SPECS, "pitch_handshaped.yaml")


def write_spec(tmp_path, mutate, base=GATE):
    """A copy of the ``base`` spec, changed by ``mutate(data)``, in ``tmp_path``; returns its path."""
    with open(base) as fh:
        data = yaml.safe_load(fh)
    mutate(data)
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


#: A one-zero lead on a gain-uncertain lag plant: least ``K/z`` = 0.01 at ``z = 100`` (the search tests).
LEAD = {
    "qft": 1, "name": "one-zero lead",
    "plant": {"expression": "g/(s/100 + 1)", "parameters": {"g": {"nominal": 1, "range": [1, 1.2], "points": 2}}},
    "frequencies": [1],
    "specs": [{"type": "output_disturbance", "weight": 0.5}],
    "controller": [{"gain": "auto"}, {"real_zero": {"free": [1, 100]}}],
}


def qftbx_designs(names):
    """``(name, problem, design, free values, gain)`` of QFTbx's own controller for each literature problem named."""
    sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
    from bench_literature import problems

    from qft.spec import load

    for p in problems():
        if p.name in names:
            problem, design = load(str(p.spec))
            gain = [float(v) for el in p.qftbx_controller for k, v in el.items() if k == "gain"][0]
            values = [float(v) for el in p.qftbx_controller for k, v in el.items() if k != "gain"]
            yield p.name, problem, design, values, gain
