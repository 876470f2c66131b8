"""The daily loop: one combined chart by default, --charts all, --xlim/--ylim, --watch, verdict and file lists."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import SPECS

from qft_cli.main import cli

GATE = os.path.join(SPECS, "pitch_handshaped.yaml")
PITCH = os.path.join(SPECS, "pitch.yaml")


def _run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_design_writes_one_combined_chart_and_lists_every_file(tmp_path):
    out = tmp_path / "o"
    res = _run("design", PITCH, "--out", out, "--points", 200, "--phase-step", 5)
    assert res.exit_code == 1
    files = sorted(p for p in os.listdir(out) if not p.startswith(".qft"))
    assert files == ["bounds.csv", "nichols.png", "summary.json", "summary.txt", "templates.csv", "templates.png"]
    wrote = res.output.strip().splitlines()[-1]
    assert wrote.startswith("wrote ") and all(f in wrote for f in files)
    text = (out / "summary.txt").read_text()
    assert text.strip().splitlines()[-1] == "overall: FAIL (frequency domain FAIL)"
    assert "verdict:" not in text and "raise |L0| by" in text and "admissible gain factors" in text
    data = json.loads((out / "summary.json").read_text())
    assert data["check"]["controller"]["admissible_gain"][0][0] == pytest.approx(1.516, abs=1e-3)


def test_design_charts_all_and_view_limits(tmp_path):
    out = tmp_path / "o"
    res = _run("design", _small(tmp_path), "--out", out, "--points", 200, "--phase-step", 5, "--charts", "all",
               "--ylim", "-40,60", "--xlim=-270,-90")
    assert res.exit_code == 0, res.output
    for label in ("stability", "tracking", "input_disturbance"):
        assert (out / f"nichols_{label}.png").exists()
    for bad, opt in ((("--ylim", "10,5"), "--ylim"), (("--xlim", "a,b"), "--xlim"), (("--ylim", "1"), "--ylim")):
        res = _run("design", GATE, "--out", tmp_path / "x", *bad)
        assert res.exit_code == 2 and opt in res.output and "Traceback" not in res.output
        assert not (tmp_path / "x").exists()


def _small(tmp_path):
    from conftest import write_spec

    def mutate(d):
        for p in d["plant"]["parameters"].values():
            p["points"] = 2
    return write_spec(tmp_path, mutate)


def test_check_time_has_one_final_verdict_line(tmp_path):
    res = _run("check", _small(tmp_path), "--points", 200, "--time", tmp_path / "t")
    assert res.exit_code == 1
    lines = res.output.strip().splitlines()
    assert lines[-1] == "overall: FAIL (frequency domain PASS; time domain FAIL)"
    assert sum(ln.startswith(("verdict:", "overall:")) for ln in lines) == 1
    assert any(ln.startswith("wrote ") and "step_envelope.png" in ln and "time.json" in ln for ln in lines)


def test_watch_rechecks_on_save(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(Path(GATE).read_text())
    proc = subprocess.Popen([sys.executable, "-m", "qft_cli.main", "check", str(spec), "--points", "200",
                             "--watch", "--watch-runs", "3"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.time() + 60
        # wait for the first check, then save twice: a broken spec (reported, no exit) and the good one again
        err = ""
        while "watching" not in err and time.time() < deadline:
            err += proc.stderr.readline()
        spec.write_text("qft: 1\nname: [broken\n")
        while err.count("watching") < 2 and time.time() < deadline:
            err += proc.stderr.readline()
        spec.write_text(Path(GATE).read_text() + "\n")
        out, rest = proc.communicate(timeout=60)
    finally:
        proc.kill()
    err += rest
    assert proc.returncode == 0
    assert err.count("--- checked in") == 3 and "not valid YAML" in err
    assert out.count("overall: PASS") == 2


def test_unknown_key_suggests_the_right_one(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text(Path(GATE).read_text().replace("frequencies:", "frequncies:", 1))
    res = _run("check", spec)
    assert res.exit_code == 2 and "did you mean 'frequencies'" in res.output


def test_range_limit_flag():
    import qft
    from qft.autodesign import range_limits

    _, search = qft.load(os.path.join(SPECS, "pitch_search.yaml"))
    st = search.controller_structure
    lows = [f.lo for _, _, f in st.free]
    flags = range_limits(st, lows)
    assert len(flags) == len(lows) and all(f["end"] == "lower" for f in flags)
    mid = [(f.lo * f.hi) ** 0.5 for _, _, f in st.free]
    assert range_limits(st, mid) == []
    # the shipped automatic design's zeros (specs/pitch_auto.yaml): the lowest sits on 0.1 rad/s
    flags = range_limits(st, [2.7926413763707973, 0.10000014475822155, 10.900630996319444])
    assert [(f["key"], f["end"]) for f in flags] == [("controller[3].real_zero", "lower")]


def test_expression_errors_point_at_the_position(tmp_path):
    res = _run("check", GATE, "--controller", "1/(s+*2)")
    assert res.exit_code == 2
    lines = res.output.splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.strip() == "1/(s+*2)")
    assert lines[k + 1].index("^") == lines[k].index("1/(s+*2)") + 5       # under the '*'
    spec = tmp_path / "s.yaml"
    spec.write_text(Path(GATE).read_text().replace('expression: "1/(', 'expression: "1/((', 1))
    res = _run("check", spec)
    assert res.exit_code == 2 and "Traceback" not in res.output
    lines = res.output.splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.strip().startswith("line 20:"))
    assert lines[k + 1].strip() == "^"
