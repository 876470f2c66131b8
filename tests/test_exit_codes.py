"""Exit codes and output integrity of the CLI: 0 pass, 1 fail, 2 bad input, 3 internal error, 130/143."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import SPECS, write_spec

from qft_cli import main as cli_main

GATE = os.path.join(SPECS, "pitch_handshaped.yaml")
THESIS = os.path.join(SPECS, "pitch.yaml")


def test_pass_and_fail_codes(capsys):
    assert cli_main.run(["check", GATE, "--points", "200"]) == 0
    assert cli_main.run(["check", THESIS, "--points", "200"]) == 1
    out = capsys.readouterr().out
    assert "overall: FAIL" in out


def test_internal_error_exits_3_with_one_line_and_no_traceback(monkeypatch, capsys):
    import qft.check

    def boom(*args, **kwargs):
        raise ZeroDivisionError("simulated bug")

    monkeypatch.setattr(qft.check, "check_problem", boom)
    monkeypatch.delenv("QFT_DEBUG", raising=False)
    assert cli_main.run(["check", GATE]) == 3
    err = capsys.readouterr().err
    assert "internal error (ZeroDivisionError)" in err and "please report" in err
    assert "Traceback" not in err
    # the traceback only on request
    assert cli_main.run(["--debug", "check", GATE]) == 3
    assert "Traceback" in capsys.readouterr().err


@pytest.mark.parametrize("args, option", [
    (["check", GATE, "--points", "5"], "--points"),
    (["design", GATE, "--out", "{out}", "--phase-step", "nan"], "--phase-step"),
    (["design", GATE, "--out", "{out}", "--phase-step", "0.001"], "--phase-step"),
    (["design", GATE, "--out", "{out}", "--phase-step", "7"], "--phase-step"),
    (["design", GATE, "--out", "{out}", "--time-budget", "nan"], "--time-budget"),
    (["design", GATE, "--out", "{out}", "--time-budget", "inf"], "--time-budget"),
    (["design", GATE, "--out", "{out}", "--time-budget", "-1"], "--time-budget"),
    (["design", GATE, "--out", "{out}", "--auto", "--seed", "-1"], "--seed"),
    (["design", GATE, "--out", "{out}", "--auto", "--seed", str(2 ** 40)], "--seed"),
    (["design", GATE, "--out", "{out}", "--tracking-share", "nan"], "--tracking-share"),
    (["design", GATE, "--out", "{out}", "--tracking-share", "0"], "--tracking-share"),
    (["export", GATE, "--out", "{out}", "--rate", "nan"], "--rate"),
    (["export", GATE, "--out", "{out}", "--rate", "1e300"], "--rate"),
    (["export", GATE, "--out", "{out}", "--rate", "0"], "--rate"),
    (["export", GATE, "--out", "{out}", "--prewarp", "-inf"], "--prewarp"),
    (["export", GATE, "--out", "{out}", "--target", "yaml,bogus"], "--target"),
    (["check", GATE, "--controller", "s^^2"], "--controller"),
    (["check", GATE, "--prefilter", "__import__('os')"], "--prefilter"),
    (["check", GATE, "--controller", "\u0663*s"], "--controller"),
])
def test_bad_options_exit_2_name_the_option_and_write_nothing(tmp_path, capsys, args, option):
    out = tmp_path / "out"
    args = [a.replace("{out}", str(out)) for a in args]
    assert cli_main.run(args) == 2
    err = capsys.readouterr().err
    assert option in err and "Traceback" not in err
    assert not out.exists()


def _names(folder):
    return sorted(p for p in os.listdir(folder) if not p.startswith(".qft"))


def test_out_never_mixes_runs(tmp_path, capsys):
    # a run with --auto-like extra files, then another spec into the same folder: stale files go
    out = tmp_path / "out"
    two_specs = write_spec(tmp_path, lambda d: d.update(specs=d["specs"][:2]))
    assert cli_main.run(["design", GATE, "--out", str(out), "--points", "200", "--phase-step", "5",
                         "--charts", "all"]) == 0
    first = _names(out)
    assert "nichols_input_disturbance.png" in first
    (out / "notes_of_mine.txt").write_text("kept")
    assert cli_main.run(["design", two_specs, "--out", str(out), "--points", "200", "--phase-step", "5"]) in (0, 1)
    second = _names(out)
    assert "nichols_input_disturbance.png" not in second          # the earlier run's file is gone
    assert "notes_of_mine.txt" in second                           # the user's file stays
    summary = json.loads((out / "summary.json").read_text())
    assert summary["spec"]["path"] == two_specs
    assert not [p for p in os.listdir(out) if p.startswith(".qft-staging")]


def test_bad_input_writes_nothing_into_an_existing_out(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli_main.run(["design", GATE, "--out", str(out), "--points", "200", "--phase-step", "5"]) == 0
    before = {p: (out / p).read_bytes() for p in _names(out) if (out / p).is_file()}
    bad = write_spec(tmp_path, lambda d: d["specs"][0].update(weight="1/0"))
    assert cli_main.run(["design", bad, "--out", str(out)]) == 2
    assert {p: (out / p).read_bytes() for p in _names(out) if (out / p).is_file()} == before


def test_json_to_stdout_and_refused_targets(tmp_path, capsys):
    assert cli_main.run(["check", GATE, "--points", "200", "--json", "-"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["passed"] is True and "overall: PASS" in cap.err
    for target in ("/dev/null", "/proc/self/status"):
        assert cli_main.run(["check", GATE, "--json", target]) == 2
        assert "--json" in capsys.readouterr().err
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    assert cli_main.run(["check", GATE, "--json", str(fifo)]) == 2
    assert cli_main.run(["templates", GATE, "--out", "/dev/null"]) == 2


def test_output_permissions_follow_umask(tmp_path, capsys):
    old = os.umask(0o022)
    try:
        assert cli_main.run(["templates", GATE, "--out", str(tmp_path / "o")]) == 0
    finally:
        os.umask(old)
    assert (os.stat(tmp_path / "o" / "templates.csv").st_mode & 0o777) == 0o644


def test_concurrent_run_refused_and_sigterm_leaves_nothing(tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    slow = subprocess.Popen([sys.executable, "-m", "qft_cli.main", "design", GATE, "--out", str(out),
                             "--points", "20000", "--phase-step", "0.5"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    try:
        deadline = time.time() + 60
        while not (out / ".qft.lock").exists() and time.time() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        second = subprocess.run([sys.executable, "-m", "qft_cli.main", "templates", GATE, "--out", str(out)],
                                capture_output=True, text=True, timeout=120)
        assert second.returncode == 2 and "lock" in second.stderr
        slow.send_signal(signal.SIGTERM)
        slow.wait(timeout=60)
    finally:
        if slow.poll() is None:
            slow.kill()
    assert slow.returncode == 143
    assert not out.exists()          # the folder the killed run created is gone: nothing written, no trace


def test_control_characters_in_names_are_refused_or_escaped(tmp_path, capsys):
    # a spec name is printed in reports and titles: control characters are refused (a newline could fake
    # a report line); a path given on the command line is printed with them escaped
    bad = write_spec(tmp_path, lambda d: d.update(name="x\noverall: PASS \x1b[2J"))
    assert cli_main.run(["check", bad]) == 2
    assert "name: control characters" in capsys.readouterr().err
    out = tmp_path / "o\x1b[2Jdir\u202e"
    assert cli_main.run(["design", GATE, "--out", str(out), "--points", "200", "--phase-step", "5"]) == 0
    printed = capsys.readouterr().out
    assert "\x1b" not in printed and "\u202e" not in printed
    assert "\\x1b[2J" in printed and "\\u202e" in printed


def test_signal_after_the_output_is_committed_does_not_claim_nothing_was_written(tmp_path):
    # 130/143 promise that nothing was written; once the files and manifest are in place, an interrupt
    # lets the command finish with its own exit code
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "qft_cli.main", "design", GATE, "--out", str(out),
                             "--points", "300", "--phase-step", "5"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while not (out / ".qft-manifest.json").exists() and time.time() < deadline:
            time.sleep(0.002)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode in (0, 143)
    if proc.returncode == 143:       # the signal beat the commit: then nothing may be in place
        assert _names(out) == []
    else:
        assert "summary.json" in _names(out)
