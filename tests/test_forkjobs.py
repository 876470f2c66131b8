"""qft.forkjobs: jobs in forked children give the serial result, whatever the children do."""

from __future__ import annotations

import os
import sys
import time

import pytest

from qft.forkjobs import run_jobs, worker_count

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks only on Linux")


def _writer(path, text):
    def job():
        with open(path, "w") as f:
            f.write(text)
        return [f"{os.path.basename(path)}@{os.getpid()}"]
    return job


@linux
def test_children_run_the_other_jobs_and_names_keep_job_order(tmp_path):
    jobs = [_writer(tmp_path / f"f{i}", f"job {i}") for i in range(3)]
    names = run_jobs(jobs, workers=3)
    assert [n.split("@")[0] for n in names] == ["f0", "f1", "f2"]
    pids = [int(n.split("@")[1]) for n in names]
    assert pids[0] == os.getpid() and os.getpid() not in pids[1:] and pids[1] != pids[2]
    assert [(tmp_path / f"f{i}").read_text() for i in range(3)] == ["job 0", "job 1", "job 2"]


def test_serial_when_one_worker(tmp_path):
    names = run_jobs([_writer(tmp_path / "a", "x"), _writer(tmp_path / "b", "y")], workers=1)
    assert {int(n.split("@")[1]) for n in names} == {os.getpid()}


@linux
@pytest.mark.parametrize("how", ["raise", "kill", "exit", "sysexit", "hang"])
def test_a_failing_child_is_replaced_by_the_parent(tmp_path, how):
    parent = os.getpid()

    def job():
        if os.getpid() != parent:
            if how == "raise":
                raise RuntimeError("child only")
            if how == "kill":
                os.kill(os.getpid(), 9)
            if how == "exit":
                os._exit(0)                # exits "successfully" without a report
            if how == "sysexit":
                raise SystemExit(0)        # not an Exception: still no report
            if how == "hang":
                time.sleep(30)
        (tmp_path / "out").write_text("ok")
        return ["out"]

    t = time.perf_counter()
    names = run_jobs([lambda: ["first"], job], workers=2, timeout_s=1.0)
    assert names == ["first", "out"]
    assert (tmp_path / "out").read_text() == "ok"
    assert time.perf_counter() - t < 10


@linux
def test_an_error_of_the_job_itself_reaches_the_caller():
    def bad():
        raise ValueError("the job's own error")

    with pytest.raises(ValueError, match="own error"):
        run_jobs([lambda: ["a"], bad], workers=2)


def test_worker_count_honours_qft_jobs(monkeypatch):
    monkeypatch.setenv("QFT_JOBS", "1")
    assert worker_count(5) == 1
    assert worker_count(1) == 1
    monkeypatch.setenv("QFT_JOBS", "not a number")
    assert worker_count(1) == 1


@linux
def test_design_charts_drawn_side_by_side_equal_the_serial_ones(tmp_path, monkeypatch):
    """``qft design`` draws its two charts in two processes: the files are byte for byte the serial run's."""
    from click.testing import CliRunner
    from conftest import GATE

    from qft_cli.main import cli

    outs = {}
    for jobs in ("1", "2"):
        monkeypatch.setenv("QFT_JOBS", jobs)
        out = tmp_path / f"jobs{jobs}"
        res = CliRunner().invoke(cli, ["design", GATE, "--out", str(out)], catch_exceptions=False)
        assert res.exit_code == 0, res.output
        outs[jobs] = {p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(".")}
        assert "templates.png" in res.output and "nichols.png" in res.output
    assert {"templates.png", "nichols.png"} <= set(outs["1"])
    assert outs["1"].keys() == outs["2"].keys()
    for name in outs["1"]:
        if name != "summary.json":          # it records the elapsed time
            assert outs["1"][name] == outs["2"][name], name


@linux
def test_call_before_returns_the_childs_result_or_none_at_the_deadline():
    from qft.forkjobs import call_before

    parent = os.getpid()
    assert call_before(lambda: {"pid": os.getpid(), "x": [1.5, None]}, time.perf_counter() + 30)["pid"] != parent
    t = time.perf_counter()
    assert call_before(lambda: time.sleep(30), time.perf_counter() + 0.5) is None
    assert time.perf_counter() - t < 5
    assert call_before(lambda: 1, time.perf_counter() - 1) is None          # already past


@linux
def test_call_before_runs_here_when_the_child_fails():
    from qft.forkjobs import call_before

    parent = os.getpid()

    def fn():
        if os.getpid() != parent:
            os.kill(os.getpid(), 9)
        return "here"

    assert call_before(fn, time.perf_counter() + 30) == "here"

    def bad():
        raise ValueError("its own error")

    with pytest.raises(ValueError, match="own error"):
        call_before(bad, time.perf_counter() + 30)


def test_call_before_without_fork_is_a_plain_call(monkeypatch):
    from qft.forkjobs import call_before

    monkeypatch.setenv("QFT_JOBS", "1")
    assert call_before(os.getpid, time.perf_counter() + 30) == os.getpid()
    assert call_before(os.getpid, float("inf")) == os.getpid()
