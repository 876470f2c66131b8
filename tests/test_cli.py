"""The command line: outputs, exit codes, the CI gate, bad input."""

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import SPECS, write_spec

from qft.io import BOUNDS_HEADER, read_bounds_csv
from qft_cli.main import cli

PITCH = os.path.join(SPECS, "pitch.yaml")
GATE = os.path.join(SPECS, "pitch_handshaped.yaml")
AUTO_GATE = os.path.join(SPECS, "pitch_auto.yaml")     # the automatic design: the CI gate's passing spec


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def test_templates_command(tmp_path):
    res = run("templates", PITCH, "--out", tmp_path)
    assert res.exit_code == 0, res.output
    with open(tmp_path / "templates.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["omega", "Iyy", "km", "is_nominal", "mag_db", "phase_deg"]
    assert len(rows) == 1 + 37 * 10
    nominal = [r for r in rows[1:] if r[3] == "1"]
    assert len(nominal) == 10
    # hand case: nominal at 1 rad/s: 1/(Iyy (j)^2 (0.1 j + 1))
    r1 = next(r for r in nominal if float(r[0]) == 1.0)
    h = 1 / (12.3e-3 * (1j) ** 2 * (0.1j + 1))
    assert float(r1[4]) == pytest.approx(20 * np.log10(abs(h)), abs=1e-9)
    assert float(r1[5]) == pytest.approx(-180 - np.degrees(np.arctan(0.1)), abs=1e-9)
    assert (tmp_path / "templates.png").stat().st_size > 10000


def test_bounds_command_csv(tmp_path):
    res = run("bounds", PITCH, "--out", tmp_path, "--phase-step", 5)
    assert res.exit_code == 0, res.output
    assert "gain margin >= 5.26 dB and phase margin >= 49.25 deg" in res.output
    with open(tmp_path / "bounds.csv") as fh:
        assert fh.readline().strip() == ",".join(BOUNDS_HEADER)
    rows = read_bounds_csv(tmp_path / "bounds.csv")
    specs = {r[0] for r in rows}
    assert specs == {"stability", "tracking", "input_disturbance", "all"}
    assert any(r[3] == -np.inf for r in rows) and all(r[3] < r[4] for r in rows)
    assert max(r[4] for r in rows if np.isfinite(r[4])) > 100      # low-frequency bounds ~116 dB
    phases = {r[2] for r in rows}
    assert phases <= set(np.arange(-360, 1, 5.0))
    assert (tmp_path / "nichols.png").stat().st_size > 20000
    for label in ("stability", "tracking", "input_disturbance"):
        assert (tmp_path / f"nichols_{label}.png").exists()


def test_bounds_without_controller_and_check_needs_one(tmp_path):
    path = write_spec(tmp_path, lambda d: (d.pop("controller"), d.pop("prefilter")))
    res = run("bounds", path, "--out", tmp_path / "b", "--svg")
    assert res.exit_code == 0, res.output
    assert (tmp_path / "b" / "nichols.svg").exists()
    res = CliRunner().invoke(cli, ["check", str(path)])
    assert res.exit_code == 2 and "controller" in res.output


def test_design_time_budget(tmp_path):
    res = CliRunner().invoke(cli, ["design", GATE, "--out", str(tmp_path / "o"), "--time-budget", "0.000001"])
    assert res.exit_code == 1 and "NOT verified" in res.output
    assert not (tmp_path / "o" / "summary.json").exists()


def test_check_gate_passes_and_thesis_design_fails(tmp_path):
    assert run("check", AUTO_GATE).exit_code == 0
    ok = run("check", GATE, "--json", tmp_path / "ok.json")
    assert ok.exit_code == 0, ok.output
    assert "overall: PASS" in ok.output and "frequency domain: PASS" in ok.output
    assert json.loads((tmp_path / "ok.json").read_text())["passed"] is True
    bad = run("check", PITCH, "--json", tmp_path / "bad.json")
    assert bad.exit_code == 1
    assert "overall: FAIL" in bad.output and "frequency domain: FAIL: stability" in bad.output
    report = json.loads((tmp_path / "bad.json").read_text())
    assert report["passed"] is False
    assert {s["type"]: s["passed"] for s in report["specs"]} == {
        "stability": False, "tracking": False, "input_disturbance": True}


def test_check_controller_override():
    res = run("check", GATE, "--controller", "0.052*s^2 + 1.3*s + 5.2 + 2.6/s")
    assert res.exit_code == 1


def test_design_command(tmp_path):
    out = tmp_path / "out"
    res = run("design", GATE, "--out", out)
    assert res.exit_code == 0, res.output
    for name in ("templates.csv", "templates.png", "bounds.csv", "nichols.png", "summary.txt", "summary.json"):
        assert (out / name).exists(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["check"]["passed"] is True and summary["plants"] == 37
    assert not [p for p in os.listdir(out) if p.startswith(".tmp")]
    assert run("design", PITCH, "--out", tmp_path / "o2").exit_code == 1


@pytest.mark.parametrize("mutate,key", [
    (lambda d: d.update(qft=7), "qft"),
    (lambda d: d.update(extra=1), "extra"),
    (lambda d: d["plant"].update(expression="1/(Iyy*s^2"), "plant.expression"),
    (lambda d: d["plant"]["parameters"]["km"].update(range=["-25%", "lots"]), "plant.parameters.km.range[1]"),
    (lambda d: d["specs"][0].update(type="robust"), "specs[0].type"),
    (lambda d: d["specs"][1].update(upper="exp(s)"), "specs[1].upper"),
    (lambda d: d.update(controller="import os"), "controller"),
    (lambda d: d.update(frequencies=[]), "frequencies"),
])
def test_bad_spec_exit_2_names_key_no_output(tmp_path, mutate, key):
    path = write_spec(tmp_path, mutate)
    out = tmp_path / "out"
    for args in (["design", path, "--out", out], ["check", path], ["bounds", path, "--out", out]):
        res = CliRunner().invoke(cli, [str(a) for a in args])
        assert res.exit_code == 2, res.output
        assert key in res.output and "Traceback" not in res.output
        assert not (tmp_path / "out").exists()


def test_bad_arguments_exit_2(tmp_path):
    res = CliRunner().invoke(cli, ["bounds", GATE, "--out", str(tmp_path / "o"), "--phase-step", "7"])
    assert res.exit_code == 2 and "--phase-step" in res.output and not (tmp_path / "o").exists()
    res = CliRunner().invoke(cli, ["check", GATE, "--prefilter", "1/(s+"])
    assert res.exit_code == 2 and "--prefilter" in res.output
    res = CliRunner().invoke(cli, ["check", str(tmp_path / "missing.yaml")])
    assert res.exit_code == 2 and "cannot read" in res.output
    (tmp_path / "broken.yaml").write_text("qft: [1\n")
    res = CliRunner().invoke(cli, ["check", str(tmp_path / "broken.yaml")])
    assert res.exit_code == 2 and "not valid YAML" in res.output
    res = CliRunner().invoke(cli, ["check", GATE, "--points", "3"])
    assert res.exit_code == 2 and "--points" in res.output


def test_console_script_runs_and_help_is_light():
    # `qft --help` must not import numpy, matplotlib or control
    code = ("import sys; from qft_cli.main import cli\n"
            "try:\n    cli(['--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('numpy', 'matplotlib', 'control', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().endswith("[]")


def test_readme_spec_example_is_valid():
    from conftest import ROOT

    from qft.spec import parse_spec

    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as fh:
        text = fh.read()
    block = text.split("```yaml\n", 1)[1].split("```", 1)[0]
    problem = parse_spec(yaml.safe_load(block))
    assert [s.type for s in problem.specs] == ["stability", "input_disturbance", "output_disturbance",
                                               "control_effort", "tracking"]
    assert problem.plant.n_plants == 37
