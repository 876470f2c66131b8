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
