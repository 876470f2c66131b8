"""Atomic writers for the CSV, JSON, text and image artefacts.

Every file is written to a temporary file in the destination folder, flushed
and renamed over the target, so a reader never sees a half-written file.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import tempfile

import numpy as np

__all__ = ["atomic_path", "write_text", "write_csv", "write_json", "save_figure",
           "write_bounds_csv", "read_bounds_csv", "write_templates_csv", "BOUNDS_HEADER"]

BOUNDS_HEADER = ("spec", "omega", "phase_deg", "forbidden_lo_db", "forbidden_hi_db")


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; rename it over ``path`` on success."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.splitext(path)[1], dir=folder)
    os.close(fd)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path, text):
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())


def _cell(x):
    if isinstance(x, (float, np.floating)):
        x = float(x)
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    return str(x)


def write_csv(path, header, rows):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow([_cell(x) for x in row])
    write_text(path, buf.getvalue())


def write_json(path, data):
    write_text(path, json.dumps(data, indent=2, allow_nan=False) + "\n")


def save_figure(fig, path, **kwargs):
    """``fig.savefig`` through a temporary file (format from ``path``'s suffix)."""
    fmt = os.path.splitext(os.fspath(path))[1].lstrip(".") or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, **kwargs)


def write_bounds_csv(path, bounds):
    write_csv(path, BOUNDS_HEADER, bounds.rows())


def read_bounds_csv(path):
    """Rows of a ``bounds.csv`` as tuples ``(spec, omega, phase_deg, lo_db, hi_db)``."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = tuple(next(reader))
        if header != BOUNDS_HEADER:
            raise ValueError(f"{path}: unexpected header {header}")
        return [(r[0], float(r[1]), float(r[2]), float(r[3]), float(r[4])) for r in reader]


def write_templates_csv(path, templates):
    header, rows = templates.table()
    write_csv(path, header, rows)
