"""CI integration: ``qft check --junit`` (parsed back by junitparser) and the pre-commit hook (run by pre-commit)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest
from conftest import SPECS
from junitparser import Failure, JUnitXml, Skipped

from qft_cli import main as cli_main
from qft_cli.precommit import main as hook_main


def _cases(path):
    xml = JUnitXml.fromfile(str(path))
    return [c for suite in xml for c in suite]


def test_junit_of_a_failing_design_names_the_worst_points(tmp_path):
    out = tmp_path / "r.xml"
    assert cli_main.run(["check", os.path.join(SPECS, "pitch.yaml"), "--points", "300", "--junit", str(out)]) == 1
    cases = {c.name: c for c in _cases(out)}
    # one test case per spec and check section, and closed-loop stability
    assert set(cases) == {f"{s}: {part}" for s in ("stability", "tracking", "input_disturbance")
                          for part in ("design frequencies", "dense grid", "beyond the grid")} | \
        {"closed-loop stability"}
    failed = {n for n, c in cases.items() if any(isinstance(r, Failure) for r in c.result)}
    assert failed == {"stability: design frequencies", "stability: dense grid", "stability: beyond the grid",
                      "tracking: dense grid", "tracking: beyond the grid"}
    msg = next(r for r in cases["stability: dense grid"].result if isinstance(r, Failure)).message
    assert "17.35 rad/s" in msg and "Iyy=0.015375" in msg and "-0.48 dB" in msg
    msg = next(r for r in cases["stability: design frequencies"].result if isinstance(r, Failure)).message
    assert "omega = 20 rad/s" in msg and "+3.61 dB" in msg        # the thesis's 20 rad/s bound, and the way out
    xml = JUnitXml.fromfile(str(out))
    suite = next(iter(xml))
    assert suite.tests == 10 and suite.failures == 5 and suite.errors == 0


def test_junit_of_a_passing_design_and_a_loop_without_certificate(tmp_path):
    out = tmp_path / "ok.xml"
    assert cli_main.run(["check", os.path.join(SPECS, "pitch_handshaped.yaml"), "--points", "300",
                         "--junit", str(out)]) == 0
    assert not any(isinstance(r, Failure) for c in _cases(out) for r in c.result)
    out = tmp_path / "stack.xml"
    assert cli_main.run(["check", os.path.join(SPECS, "pitch_ardupilot.yaml"), "--points", "300",
                         "--junit", str(out)]) == 0
    skipped = [c.name for c in _cases(out) if any(isinstance(r, Skipped) for r in c.result)]
    assert skipped and all(n.endswith("beyond the grid") for n in skipped)   # firmware loops: dense grid only


def test_junit_target_refused_when_not_a_regular_file(tmp_path):
    d = tmp_path / "adir"
    d.mkdir()
    assert cli_main.run(["check", os.path.join(SPECS, "pitch.yaml"), "--junit", str(d)]) == 2


def test_hook_checks_design_specs_and_skips_flight_specs(capsys):
    code = hook_main([os.path.join(SPECS, "pitch_handshaped.yaml"), os.path.join(SPECS, "quadrotor.yaml")])
    err = capsys.readouterr().err
    assert code == 0 and "quadrotor.yaml: not a qft design spec, skipped" in err
    assert hook_main([os.path.join(SPECS, "pitch_handshaped.yaml"), os.path.join(SPECS, "pitch.yaml")]) == 1


def test_hook_exit_2_beats_a_failing_design(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("qft: 1\nname: x\nplant: 3\n")
    assert hook_main([os.path.join(SPECS, "pitch.yaml"), str(bad)]) == 2


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")
def test_pre_commit_runs_the_hook_in_a_temporary_repository(tmp_path):
    # pre-commit itself installs this repository's hook (its committed state) and runs it on a commit
    root = os.path.dirname(SPECS)
    if subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True).returncode != 0:
        pytest.skip("not a git checkout")
    repo = tmp_path / "repo"
    repo.mkdir()
    env = dict(os.environ, PRE_COMMIT_HOME=str(tmp_path / "cache"), GIT_AUTHOR_NAME="t", GIT_AUTHOR_EMAIL="t@t",
               GIT_COMMITTER_NAME="t", GIT_COMMITTER_EMAIL="t@t")
    subprocess.run(["git", "init", "-q"], cwd=repo, check=True, env=env)
    rev = subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True, text=True,
                         check=True).stdout.strip()
    (repo / ".pre-commit-config.yaml").write_text(
        f"repos:\n  - repo: {root}\n    rev: {rev}\n    hooks:\n      - id: qft-check\n")
    shutil.copy(os.path.join(SPECS, "pitch_handshaped.yaml"), repo / "good.yaml")
    shutil.copy(os.path.join(SPECS, "pitch.yaml"), repo / "thesis.yaml")
    run = [sys.executable, "-m", "pre_commit", "run", "--files"]
    ok = subprocess.run(run + ["good.yaml"], cwd=repo, capture_output=True, text=True, env=env, timeout=900)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    bad = subprocess.run(run + ["thesis.yaml"], cwd=repo, capture_output=True, text=True, env=env, timeout=900)
    assert bad.returncode == 1 and "qft check" in bad.stdout
