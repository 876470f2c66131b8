"""Independent file-writing jobs (chart rendering) run side by side in forked processes.

Drawing and saving a chart with Agg is pure CPU work that holds the GIL, and a
design writes at least two charts (templates and the Nichols chart): on a
machine with two or more cores they can be rendered at the same time.  A job is
a callable with no arguments that writes files (into an
:class:`qft.outdir.OutputDir` staging folder) and returns the list of the names
it wrote.  :func:`run_jobs` runs the first job in this process and each other
job in a forked child, which inherits everything it needs (no pickling), and
sends its list of names back through a pipe.

Why a result can be trusted: a job's output is a pure function of data the
child inherited, and a job is idempotent (it writes the same files with the same
content).  So whenever a child does not report success (it raised, was killed,
timed out, or its report does not parse), the parent runs that job again itself
and overwrites whatever the child left: the serial result, and the job's own
exception if it has one (which then reaches the caller as in a serial run).
Nothing is forked where ``os.fork`` is unavailable or unsafe (not Linux), with
fewer than two jobs or cores, or with ``QFT_JOBS=1`` in the environment.
"""

from __future__ import annotations

import json
import math
import os
import select
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

__all__ = ["run_jobs", "call_before", "can_fork", "worker_count"]

T = TypeVar("T")

#: Seconds the parent waits for a child's report before running the job itself.
CHILD_TIMEOUT_S = 120.0


def can_fork() -> bool:
    """Whether jobs may run in forked children here (Linux, and ``QFT_JOBS`` is not 1)."""
    return (sys.platform.startswith("linux") and hasattr(os, "fork")
            and os.environ.get("QFT_JOBS", "").strip() != "1")


def worker_count(n_jobs: int) -> int:
    """Processes to use for ``n_jobs`` jobs: 1 (serial) unless forking is available and useful.

    ``QFT_JOBS`` (a positive integer) caps the count; 1 makes every run serial.
    """
    if n_jobs < 2 or not can_fork():
        return 1
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    cap = os.environ.get("QFT_JOBS", "").strip()
    if cap:
        try:
            cores = min(cores, max(1, int(cap)))
        except ValueError:
            pass
    return max(1, min(n_jobs, cores))


def _child(job: Callable[[], Any], wfd: int, encode: Callable[[Any], bytes]) -> None:
    """Run ``job`` in the child, send ``encode(result)``, exit without the parent's clean-up (never returns)."""
    code = 1
    try:
        view = memoryview(encode(job()))
        while view:
            view = view[os.write(wfd, view):]
        code = 0
    except BaseException:                     # the parent runs the job again and sees the error itself
        code = 1
    finally:
        os._exit(code)


def _fork(job: Callable[[], Any], encode: Callable[[Any], bytes]) -> tuple[int, int] | None:
    """Start ``job`` in a forked child: ``(pid, read end of its pipe)``, or None when the fork fails."""
    rfd, wfd = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        pid = os.fork()
    except OSError:
        os.close(rfd)
        os.close(wfd)
        return None
    if pid == 0:                                       # pragma: no cover  (the child; exits in _child)
        os.close(rfd)
        _child(job, wfd, encode)
    os.close(wfd)
    return pid, rfd


def _read(pid: int, rfd: int, deadline: float) -> tuple[bytes | None, bool]:
    """``(report, timed_out)``: the child's bytes when it exited 0, else None; past ``deadline``
    (``time.monotonic()``) the child is killed."""
    chunks = []
    timed_out = False
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError
            ready, _, _ = select.select([rfd], [], [], left)
            if not ready:
                raise TimeoutError
            chunk = os.read(rfd, 65536)
            if not chunk:
                break
            chunks.append(chunk)
    except TimeoutError:
        timed_out = True
    except OSError:
        pass
    finally:
        os.close(rfd)
    if timed_out:
        _kill(pid)
        return None, True
    try:
        _, status = os.waitpid(pid, 0)
    except ChildProcessError:
        return None, False
    if not os.WIFEXITED(status) or os.WEXITSTATUS(status) != 0:
        return None, False
    return b"".join(chunks), False


def _kill(pid: int) -> None:
    try:
        os.kill(pid, 9)
        os.waitpid(pid, 0)
    except (ProcessLookupError, ChildProcessError, OSError):
        pass


def _encode_names(names: list[str]) -> bytes:
    return json.dumps([str(n) for n in names]).encode("utf-8")


def _collect(pid: int, rfd: int, deadline: float) -> list[str] | None:
    """The names a child reports, or None when it failed, timed out or is gone."""
    data, _ = _read(pid, rfd, deadline)
    if data is None:
        return None
    try:
        names = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return None
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        return None
    return names


def call_before(fn: Callable[[], T], deadline: float) -> T | None:
    """``fn()``, abandoned at ``deadline`` (a ``time.perf_counter()`` value): None when abandoned.

    Where forking is possible (:func:`can_fork`) ``fn`` runs in a forked child that sends its
    pickled result through a pipe, and the parent kills the child when the deadline passes.
    Elsewhere, with an infinite deadline, or when the child fails for any other reason (it raised,
    was killed by something else, its result does not unpickle), ``fn`` runs in this process,
    uninterruptibly, as a serial run would: its result, or its own exception.

    Example
    -------
    >>> import time
    >>> call_before(lambda: 6 * 7, time.perf_counter() + 60)
    42
    """
    import pickle

    if not math.isfinite(deadline) or not can_fork():
        return fn()
    left = deadline - time.perf_counter()
    if left <= 0:
        return None
    started = _fork(fn, lambda r: pickle.dumps(r, protocol=pickle.HIGHEST_PROTOCOL))
    if started is None:
        return fn()
    data, timed_out = _read(*started, time.monotonic() + left)
    if timed_out:
        return None
    if data:
        try:
            return pickle.loads(data)
        except Exception:                              # noqa: BLE001 - an unreadable result: run it here instead
            pass
    return fn()


def run_jobs(jobs: Sequence[Callable[[], list[str]]], workers: int | None = None,
             timeout_s: float = CHILD_TIMEOUT_S) -> list[str]:
    """Run ``jobs`` (each writes files and returns their names); the names, in job order.

    Parameters
    ----------
    jobs : sequence of callables
        Idempotent file-writing jobs without arguments, each returning the
        names of the files it wrote.
    workers : int, optional
        Processes to use, this one included (default :func:`worker_count`).
    timeout_s : float
        Seconds to wait for a child before running its job here instead.

    Returns
    -------
    list of str
        The concatenated names, in the order of ``jobs`` (whichever process ran them).

    Example
    -------
    >>> run_jobs([lambda: ["a"], lambda: ["b", "c"]])
    ['a', 'b', 'c']
    """
    n = len(jobs)
    workers = worker_count(n) if workers is None else max(1, min(int(workers), n))
    if workers < 2:
        return [name for job in jobs for name in job()]
    results: list[list[str] | None] = [None] * n
    children: dict[int, tuple[int, int]] = {}          # job index -> (pid, read end)
    try:
        # jobs 1.. go to children, at most workers - 1 at a time; job 0 (and any job a child
        # could not take) runs here
        pending = list(range(1, n))
        for i in pending[:workers - 1]:
            started = _fork(jobs[i], _encode_names)
            if started is not None:
                children[i] = started
        results[0] = list(jobs[0]())
        deadline = time.monotonic() + timeout_s
        for i, (pid, rfd) in list(children.items()):
            results[i] = _collect(pid, rfd, deadline)
            del children[i]
    finally:
        for pid, rfd in children.values():             # an exception here: stop the children
            _kill(pid)
            try:
                os.close(rfd)
            except OSError:
                pass
    for i in range(n):
        if results[i] is None:                         # not forked, or the child failed: run it here
            results[i] = list(jobs[i]())
    return [name for r in results for name in (r or [])]
