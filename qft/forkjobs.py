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
import os
import select
import sys
import time
from collections.abc import Callable, Sequence

__all__ = ["run_jobs", "worker_count"]

#: Seconds the parent waits for a child's report before running the job itself.
CHILD_TIMEOUT_S = 120.0


def worker_count(n_jobs: int) -> int:
    """Processes to use for ``n_jobs`` jobs: 1 (serial) unless forking is available and useful.

    ``QFT_JOBS`` (a positive integer) caps the count; 1 makes every run serial.
    """
    if n_jobs < 2 or not sys.platform.startswith("linux") or not hasattr(os, "fork"):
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


def _child(job: Callable[[], list[str]], wfd: int) -> None:
    """Run ``job`` in the child and exit it without running the parent's clean-up (never returns)."""
    code = 1
    try:
        names = job()
        data = json.dumps([str(n) for n in names]).encode("utf-8")
        view = memoryview(data)
        while view:
            view = view[os.write(wfd, view):]
        code = 0
    except BaseException:                     # the parent runs the job again and sees the error itself
        code = 1
    finally:
        os._exit(code)


def _collect(pid: int, rfd: int, deadline: float) -> list[str] | None:
    """The names a child reports, or None when it failed, timed out or is gone."""
    chunks = []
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
    except (TimeoutError, OSError):
        _kill(pid)
        return None
    finally:
        os.close(rfd)
    try:
        _, status = os.waitpid(pid, 0)
    except ChildProcessError:
        return None
    if not os.WIFEXITED(status) or os.WEXITSTATUS(status) != 0:
        return None
    try:
        names = json.loads(b"".join(chunks).decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return None
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        return None
    return names


def _kill(pid: int) -> None:
    try:
        os.kill(pid, 9)
        os.waitpid(pid, 0)
    except (ProcessLookupError, ChildProcessError, OSError):
        pass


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
            rfd, wfd = os.pipe()
            sys.stdout.flush()
            sys.stderr.flush()
            pid = os.fork()
            if pid == 0:                               # pragma: no cover  (the child; exits in _child)
                os.close(rfd)
                _child(jobs[i], wfd)
            os.close(wfd)
            children[i] = (pid, rfd)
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
