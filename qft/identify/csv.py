"""The time-series CSV of a chirp experiment (what ``qft simulate --scenario chirp`` writes).

Format (one axis per file):

- optional comment lines starting with ``#`` before the header;
- a header naming the columns, in any order: ``time_s`` (s), ``injection`` (the injected
  signal, any unit), ``actuator`` (the actuator command with the injection included, N m),
  and at least one of ``rate_rad_s`` (body rate of the axis, rad/s) and ``angle_rad``
  (its angle, rad); no other names;
- one row per sample, every cell a finite number; times increasing strictly (a jittered
  grid is resampled, see :meth:`~qft.identify.estimate.ChirpRecord.uniform`).

Every problem is reported with the file, line and column (``run.csv:12: column 'actuator'
(3): expected a finite number, got 'x'``), at most :data:`MAX_PROBLEMS` of them; the CLI
exits 2.
"""

from __future__ import annotations

import math
import os
import stat

from ..errors import SpecError
from .estimate import ChirpRecord

__all__ = ["read_chirp_csv", "COLUMNS", "REQUIRED", "MAX_BYTES", "MAX_PROBLEMS"]

#: Every column a chirp CSV may have.
COLUMNS = ("time_s", "injection", "actuator", "rate_rad_s", "angle_rad")
#: Columns every chirp CSV has (plus one of ``rate_rad_s``, ``angle_rad``).
REQUIRED = ("time_s", "injection", "actuator")
#: Largest file read (bytes): an hour at 1 kHz is about 300 MB of CSV.
MAX_BYTES = 512 << 20
#: Problems reported before the reader stops.
MAX_PROBLEMS = 20


def _read_text(path) -> str:
    name = os.fspath(path)
    try:
        st = os.stat(name)
    except OSError as exc:
        raise SpecError(f"{name}: cannot read: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise SpecError(f"{name}: not a regular file")
    if st.st_size > MAX_BYTES:
        raise SpecError(f"{name}: {st.st_size} bytes; at most {MAX_BYTES} are read")
    try:
        with open(name, "rb") as fh:
            data = fh.read(MAX_BYTES + 1)
        return data.decode("utf-8-sig")       # a leading byte-order mark (spreadsheet exports) dropped
    except UnicodeDecodeError as exc:
        raise SpecError(f"{name}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise SpecError(f"{name}: cannot read: {exc.strerror}") from None


def read_chirp_csv(path) -> ChirpRecord:
    """Read a chirp experiment's CSV (see the module docstring for the columns).

    Parameters
    ----------
    path : str or path-like
        The CSV file.

    Returns
    -------
    ChirpRecord
        Uniformly sampled (resampled if the times jitter), ``actuator_unit='N m'``.

    Raises
    ------
    SpecError
        Every problem found (up to :data:`MAX_PROBLEMS`), each naming the file, line and column.

    Example
    -------
    >>> import tempfile, numpy as np
    >>> t = np.arange(400) / 100
    >>> rows = "\\n".join(f"{a},{np.sin(9 * a)},{np.sin(9 * a)},{np.cos(9 * a)}" for a in t)
    >>> with tempfile.NamedTemporaryFile("w", suffix=".csv", delete=False) as fh:
    ...     _ = fh.write("# a test\\ntime_s,injection,actuator,rate_rad_s\\n" + rows + "\\n")
    >>> rec = read_chirp_csv(fh.name)
    >>> rec.time_s.size, round(rec.fs_hz, 6), rec.angle_rad is None
    (400, 100.0, True)
    """
    name = os.fspath(path)
    text = _read_text(name)
    lines = text.splitlines()
    k = 0
    while k < len(lines) and (not lines[k].strip() or lines[k].lstrip().startswith("#")):
        k += 1
    if k == len(lines):
        raise SpecError(f"{name}: no header line (expected columns {', '.join(COLUMNS)})")
    header = [h.strip() for h in lines[k].split(",")]
    problems = []
    unknown = [h for h in header if h not in COLUMNS]
    if unknown:
        problems.append(f"{name}:{k + 1}: unknown column(s) {', '.join(repr(u) for u in unknown)}; "
                        f"expected {', '.join(COLUMNS)}")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        problems.append(f"{name}:{k + 1}: repeated column(s) {', '.join(repr(d) for d in dup)}")
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        problems.append(f"{name}:{k + 1}: missing column(s) {', '.join(missing)} (the header has "
                        f"{', '.join(header)})")
    if "rate_rad_s" not in header and "angle_rad" not in header:
        problems.append(f"{name}:{k + 1}: needs a rate_rad_s or an angle_rad column")
    if problems:
        raise SpecError(problems)
    cols: list[list[float]] = [[] for _ in header]
    where: list[int] = []                     # the file line of each row
    for i in range(k + 1, len(lines)):
        line = lines[i]
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != len(header):
            problems.append(f"{name}:{i + 1}: {len(cells)} cells, the header has {len(header)}")
        else:
            for j, (cell, col) in enumerate(zip(cells, header)):
                try:
                    v = float(cell)
                except ValueError:
                    v = math.nan
                if not math.isfinite(v):
                    problems.append(f"{name}:{i + 1}: column {col!r} ({j + 1}): expected a finite number, "
                                    f"got {cell.strip()[:40]!r}")
                cols[j].append(v)
            where.append(i + 1)
        if len(problems) >= MAX_PROBLEMS:
            problems.append(f"{name}: stopped after {MAX_PROBLEMS} problems")
            break
    if problems:
        raise SpecError(problems)
    data = dict(zip(header, cols))
    t = data["time_s"]
    for i in range(1, len(t)):
        if not t[i] > t[i - 1]:
            raise SpecError(f"{name}:{where[i]}: column 'time_s' ({header.index('time_s') + 1}): times must "
                            f"increase strictly ({t[i]!r} after {t[i - 1]!r})")
    return ChirpRecord.uniform(t, data["injection"], data["actuator"], data.get("rate_rad_s"),
                               data.get("angle_rad"), actuator_unit="N m", source=f"{name} (csv)")
