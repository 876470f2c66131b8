"""qft check --certify: proved, refuted (with a counterexample plant) or inconclusive; only a proof passes."""

import json
import os

import numpy as np
import pytest
from conftest import SPECS

from qft_cli import main as cli_main

FLEX = os.path.join(SPECS, "flexible_mode.yaml")
ROBUST = "0.015*(s/0.5+1)/(s/10+1)/(s/30+1)^2"      # gain-stabilized: holds over the whole box


def test_grid_pass_refuted_between_grid_points(tmp_path, capsys):
    report = tmp_path / "r.json"
    assert cli_main.run(["check", FLEX, "--points", "300", "--json", str(report)]) == 0   # the grid: PASS
    capsys.readouterr()
    assert cli_main.run(["check", FLEX, "--points", "300", "--certify", "--certify-budget", "20",
                         "--json", str(report)]) == 1
    out = capsys.readouterr().out
    assert "REFUTED" in out and "counterexample" in out and "overall: FAIL" in out
    data = json.loads(report.read_text())
    assert data["passed"] is True and data["overall_passed"] is False     # grid verdict vs the box
    c = data["certify"]["specs"]["specs"][0]["counterexample"]
    # the counterexample lies between the grid points of wn (40, 50, 60) and violates |T| <= 1.5 there
    assert c["parameters"]["wn"] not in (40.0, 50.0, 60.0) and c["value"] > 1.5
    k, J, wn, zeta = (c["parameters"][n] for n in ("k", "J", "wn", "zeta"))
    w = c["omega"]
    s = 1j * w
    P = k / (J * s ** 2) * wn ** 2 / (s ** 2 + 2 * zeta * wn * s + wn ** 2)
    import qft

    _, design = qft.load(FLEX)
    C = design.realized_controller.freqresp(np.array([w]))[0]
    assert abs(C * P / (1 + C * P)) == pytest.approx(c["value"], rel=1e-6)
    assert data["evidence"]["box_certified"] is False


def test_robust_design_proved_over_the_box(tmp_path, capsys):
    report = tmp_path / "r.json"
    assert cli_main.run(["check", FLEX, "--points", "300", "--controller", ROBUST, "--certify",
                         "--certify-budget", "30", "--json", str(report)]) == 0
    out = capsys.readouterr().out
    assert "PROVED" in out and "for every plant of the parameter box" in out
    data = json.loads(report.read_text())
    assert data["certify"]["status"] == "proved" and data["evidence"]["box_certified"] is True


def test_pitch_handshaped_proved_on_every_spec(capsys):
    # the DC-closing tracking corridor included (the corridor polynomials cancel its DC value)
    assert cli_main.run(["check", os.path.join(SPECS, "pitch_handshaped.yaml"), "--points", "300", "--certify",
                         "--certify-budget", "10"]) == 0
    out = capsys.readouterr().out
    assert "PROVED" in out and "overall: PASS" in out


def test_inconclusive_is_not_a_pass(capsys):
    # toolbox_ex2_auto: tracking margin +0.004 dB near 19 rad/s over a 10x gain and pole range; a 2 s
    # budget does not prove it: exit 1, and it says why
    assert cli_main.run(["check", os.path.join(SPECS, "toolbox_ex2_auto.yaml"), "--points", "300", "--certify",
                         "--certify-budget", "2"]) == 1
    out = capsys.readouterr().out
    assert "INCONCLUSIVE" in out and "tracking" in out and "overall: FAIL" in out
