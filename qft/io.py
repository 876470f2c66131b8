"""Atomic writers for the CSV, JSON, text and image artefacts.

Every file is written to a temporary file in the destination folder, flushed
and renamed over the target, so a reader never sees a half-written file.  The
temporary file is created with mode ``0o666`` less the umask (not the ``0600``
of :func:`tempfile.mkstemp`), so the result has the permissions of a file made
by ``open()``.  Targets that a rename cannot replace by a regular file -- device
nodes, FIFOs, sockets, folders, anything under ``/proc``, ``/sys`` or ``/dev`` --
are refused with :class:`qft.outdir.OutputError` (see
:func:`qft.outdir.check_output_file`).  For a whole ``--out DIR`` use
:class:`qft.outdir.OutputDir` and pass ``out.path(name)`` to these writers.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Sequence
from typing import Any, Protocol

import numpy as np

from qft.outdir import atomic_path

__all__ = ["json_text", "csv_text", "bounds_csv_text", "templates_csv_text", "atomic_path", "write_text",
           "write_csv", "write_json", "read_bounds_csv", "BOUNDS_HEADER"]

BOUNDS_HEADER = ("spec", "omega", "phase_deg", "forbidden_lo_db", "forbidden_hi_db")


class _HasRows(Protocol):
    def rows(self) -> Iterable[Sequence[Any]]: ...


class _HasTable(Protocol):
    def table(self) -> tuple[Sequence[str], Iterable[Sequence[Any]]]: ...


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8, ``\\n`` line ends, synced to disk).

    Parameters
    ----------
    path : str or os.PathLike
        Target file; see :func:`atomic_path` for what is refused.
    text : str
        The whole content.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_text(os.path.join(d, "a.txt"), "x\\n")
    ...     Path(os.path.join(d, "a.txt")).read_text()
    'x\\n'
    """
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())


def _cell(x: Any) -> str:
    if isinstance(x, (float, np.floating)):
        x = float(x)
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    return str(x)


def write_csv(path: str | os.PathLike[str], header: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    """Write a CSV file atomically; floats keep full precision, infinities are ``inf``/``-inf``.

    Parameters
    ----------
    path : str or os.PathLike
        Target file.
    header : sequence of str
        Column names.
    rows : iterable of sequences
        One sequence per row; floats are written with ``repr`` (round-trip exact).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_csv(os.path.join(d, "t.csv"), ["omega", "mag_db"], [(1.0, float("-inf"))])
    ...     Path(os.path.join(d, "t.csv")).read_text()
    'omega,mag_db\\n1.0,-inf\\n'
    """
    write_text(path, csv_text(header, rows))


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as indented JSON atomically; NaN and infinities are refused.

    Parameters
    ----------
    path : str or os.PathLike
        Target file.
    data : object
        JSON-serializable data (``ValueError`` for NaN/inf floats).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_json(os.path.join(d, "r.json"), {"passed": True})
    ...     Path(os.path.join(d, "r.json")).read_text()
    '{\\n  "passed": true\\n}\\n'
    """
    write_text(path, json_text(data))


def json_text(data: Any) -> str:
    """``data`` as the indented JSON text every qft JSON file holds; NaN and infinities are refused.

    Examples
    --------
    >>> json_text({"passed": True})
    '{\\n  "passed": true\\n}\\n'
    """
    return json.dumps(data, indent=2, allow_nan=False) + "\n"


def read_bounds_csv(path: str | os.PathLike[str]) -> list[tuple[str, float, float, float, float]]:
    """Rows of a ``bounds.csv`` as tuples ``(spec, omega, phase_deg, lo_db, hi_db)``.

    Parameters
    ----------
    path : str or os.PathLike
        A ``bounds.csv`` (as :func:`bounds_csv_text` renders it).

    Returns
    -------
    list of tuple
        ``(spec, omega [rad/s], phase_deg [deg], forbidden_lo_db [dB], forbidden_hi_db [dB])``.

    Raises
    ------
    ValueError
        The header is not :data:`BOUNDS_HEADER`.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = os.path.join(d, "bounds.csv")
    ...     write_csv(p, BOUNDS_HEADER, [("all", 1.0, -180.0, -3.0, float("inf"))])
    ...     read_bounds_csv(p)
    [('all', 1.0, -180.0, -3.0, inf)]
    """
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = tuple(next(reader))
        if header != BOUNDS_HEADER:
            raise ValueError(f"{path}: unexpected header {header}")
        return [(r[0], float(r[1]), float(r[2]), float(r[3]), float(r[4])) for r in reader]


def csv_text(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """The text of a CSV table (as :func:`write_csv` writes it), for writers such as :class:`qft.outdir.OutputDir`."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow([_cell(x) for x in row])
    return buf.getvalue()


def bounds_csv_text(bounds: _HasRows) -> str:
    """The text of ``bounds.csv`` (header :data:`BOUNDS_HEADER`)."""
    return csv_text(BOUNDS_HEADER, bounds.rows())


def templates_csv_text(templates: _HasTable) -> str:
    """The text of ``templates.csv``."""
    header, rows = templates.table()
    return csv_text(header, rows)
