"""Output integrity: staged, locked, manifest-tracked output folders and safe single files.

A command that writes several artefacts into ``--out DIR`` does so through
:class:`OutputDir`.  Everything is first written into a private staging folder
``DIR/.qft-staging-XXXX/``; only when the ``with`` block ends without an
exception are the files renamed into place, the files an earlier run listed in
``DIR/.qft-manifest.json`` but this run did not produce are removed, and the new
manifest is written.  An exception, Ctrl-C or SIGTERM (see
:func:`install_signal_handlers`) inside the block leaves ``DIR`` as it was.  An
advisory lock ``DIR/.qft.lock`` (``flock``) keeps two runs from writing into the
same folder at once; the kernel releases it when a process dies, even by SIGKILL.

A command that writes one file (``qft check --json FILE``) uses
:func:`check_output_file` and :func:`write_file_atomic`, which refuse device
nodes, FIFOs, sockets, folders and anything under ``/proc``, ``/sys`` or ``/dev``.

Every file is created with mode ``0o666`` (folders ``0o777``) and the kernel
applies the process umask (and any default ACL), so outputs get the same
permissions as files made by ``open()``: ``0644`` under umask ``022``.

Limits
------
* The commit is atomic file by file, not for the folder as a whole: a reader
  that lists ``DIR`` during the commit can see some new and some old files.
  Before anything is moved, the manifest is rewritten to list old and new files,
  so a run killed mid-commit is cleaned up by the next run.
* Only files listed in the previous manifest are ever deleted.  A folder that
  holds output of a qft version that wrote no manifest keeps those files (for
  example an old ``nichols_tracking.png``); delete them by hand once.
* ``flock`` locks are advisory and may not work across hosts on some network
  file systems (NFS before v4 may emulate them per host only).
* POSIX only (``fcntl``, ``dir_fd``); qft targets Linux.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import fcntl
import json
import os
import secrets
import shutil
import signal
import stat
import tempfile
import threading
from collections.abc import Iterator
from types import TracebackType

from qft.errors import QFTError

__all__ = ["check_distinct", "atomic_path", "OutputError", "OutputDir", "OutputSubdir", "check_output_file",
           "write_file_atomic", "create_temp_file", "current_umask", "install_signal_handlers",
           "ignore_signals_from_now", "deferred_signals", "escape_control", "LOCK_NAME", "MANIFEST_NAME",
           "STAGING_PREFIX"]

LOCK_NAME = ".qft.lock"
MANIFEST_NAME = ".qft-manifest.json"
STAGING_PREFIX = ".qft-staging-"
_TMP_PREFIX = ".qft-tmp-"
# Names a caller may not use at the top of DIR: they belong to the machinery above.
_RESERVED_PREFIXES = (".qft-", ".qft.")
_FORBIDDEN_ROOTS = ("/proc", "/sys", "/dev")
_MANIFEST_MAX_BYTES = 16 * 1024 * 1024
_DIR_FLAGS = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC


class OutputError(QFTError, OSError):
    """An output path cannot be written safely (device, FIFO, locked folder, ...).

    The message names the option (``--out``, ``--json``) and the path.
    """

    def __init__(self, message: str) -> None:
        # OSError's constructor would reinterpret (errno, strerror) pairs; keep one message.
        super().__init__(message)
        self.message = message

    def __str__(self) -> str:
        return self.message


# ----------------------------------------------------------------------------- text

_BIDI = frozenset(range(0x202A, 0x202F)) | frozenset(range(0x2066, 0x206A))


def _needs_escape(code: int) -> bool:
    return (code < 0x20 and code not in (0x09, 0x0A)) or 0x7F <= code <= 0x9F or code in _BIDI \
        or 0xD800 <= code <= 0xDFFF


def escape_control(text: str) -> str:
    r"""Escape characters that would act on a terminal instead of being shown.

    C0 controls except newline and tab, DEL and C1 controls become ``\xNN``;
    the bidirectional embeddings/overrides/isolates U+202A-U+202E and
    U+2066-U+2069, and lone surrogates (undecodable bytes of a file name read
    with ``surrogateescape``) become ``\uNNNN``.  Everything else, backslashes
    included, is kept as is, so the result is for display, not a reversible
    encoding.

    Parameters
    ----------
    text : str
        A file name or user-supplied text about to be printed.

    Returns
    -------
    str
        ``text`` with the characters above escaped.

    Examples
    --------
    >>> escape_control("bad\x1b[31mname\u202e.txt\n")
    'bad\\x1b[31mname\\u202e.txt\n'
    """
    if not any(_needs_escape(ord(c)) for c in text):
        return text
    out = []
    for c in text:
        code = ord(c)
        if not _needs_escape(code):
            out.append(c)
        elif code <= 0xFF:
            out.append(f"\\x{code:02x}")
        else:
            out.append(f"\\u{code:04x}")
    return "".join(out)


def _show(path: str | os.PathLike[str]) -> str:
    return escape_control(os.fspath(path))


# ----------------------------------------------------------------------------- permissions

def current_umask() -> int:
    """The process umask, read without changing it where the OS allows.

    On Linux >= 4.7 the value comes from ``/proc/self/status``; elsewhere it is
    read by setting and restoring it (``os.umask``), which is momentarily
    visible to other threads creating files.

    Returns
    -------
    int
        The umask, for example ``0o022``.

    Examples
    --------
    >>> 0 <= current_umask() <= 0o777
    True
    """
    with contextlib.suppress(OSError, ValueError):
        with open("/proc/self/status", encoding="ascii", errors="replace") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    with _UMASK_LOCK:
        old = os.umask(0o077)
        os.umask(old)
    return old


_UMASK_LOCK = threading.Lock()


def create_temp_file(folder: str, prefix: str = _TMP_PREFIX, suffix: str = "") -> tuple[int, str]:
    """Create a new, empty file with a random name in ``folder``, mode ``0o666 & ~umask``.

    Unlike :func:`tempfile.mkstemp` (which creates ``0600`` files) the kernel
    applies the umask and default ACLs, so once renamed over its target the
    file has normal permissions.

    Parameters
    ----------
    folder : str
        Existing folder to create the file in.
    prefix, suffix : str
        Parts of the file name around 16 random hex digits.

    Returns
    -------
    fd : int
        A descriptor open for writing (close it).
    path : str
        The path of the new file.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     fd, p = create_temp_file(d, suffix=".json")
    ...     os.close(fd)
    ...     p.endswith(".json")
    True
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
    for _ in range(100):
        path = os.path.join(folder, f"{prefix}{secrets.token_hex(8)}{suffix}")
        try:
            return os.open(path, flags, 0o666), path
        except FileExistsError:
            continue
    raise FileExistsError(errno.EEXIST, "no free temporary file name", folder)


# ----------------------------------------------------------------------------- path checks

def _under_forbidden_root(path: str) -> str | None:
    for candidate in (os.path.abspath(path), os.path.realpath(path)):
        for root in _FORBIDDEN_ROOTS:
            if candidate == root or candidate.startswith(root + "/"):
                return root
    return None


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISREG(mode):
        return "a regular file"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "a special file"


def _check_file_target(path: str, option: str) -> None:
    shown = f"{option} {_show(path)}"
    if not path:
        raise OutputError(f"{option}: the output path is empty")
    root = _under_forbidden_root(path)
    if root is not None:
        raise OutputError(f"{shown}: refusing to write under {root}; give a path to a regular file")
    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        st = None
    except OSError as exc:
        raise OutputError(f"{shown}: cannot inspect the path: {exc.strerror}") from exc
    if st is not None:
        if stat.S_ISLNK(st.st_mode):
            try:
                target = os.stat(path)
            except OSError:
                target = None  # dangling: the rename replaces the link itself
            if target is not None and not stat.S_ISREG(target.st_mode):
                raise OutputError(f"{shown}: is a symlink to {_kind(target.st_mode)}; "
                                  "give a path to a regular file")
        elif not stat.S_ISREG(st.st_mode):
            raise OutputError(f"{shown}: is {_kind(st.st_mode)}; give a path to a regular file")
    parent = os.path.dirname(os.path.abspath(path))
    with contextlib.suppress(FileNotFoundError, NotADirectoryError):
        pst = os.stat(parent)
        if not stat.S_ISDIR(pst.st_mode):
            raise OutputError(f"{shown}: the parent {_show(parent)} is {_kind(pst.st_mode)}, not a directory")


def check_distinct(outputs: dict, inputs=()) -> None:
    """Refuse single-file outputs that are one of the run's inputs or the same file as another output.

    ``outputs`` maps an option (``"--json"``) to its path (``"-"`` and None are skipped); ``inputs``
    are the files the run reads.  Paths are compared after resolving links.

    Example
    -------
    >>> check_distinct({"--json": "r.json", "--junit": "r.json"})
    Traceback (most recent call last):
    ...
    qft.outdir.OutputError: --junit r.json: the same file as --json; give each output its own file
    """
    seen: dict[str, str] = {}
    ins = {os.path.realpath(os.fspath(p)): os.fspath(p) for p in inputs if p is not None and os.fspath(p) != "-"}
    for option, path in outputs.items():
        if path is None or os.fspath(path) == "-":
            continue
        real = os.path.realpath(os.fspath(path))
        if real in ins:
            raise OutputError(f"{option} {_show(os.fspath(path))}: is the input {_show(ins[real])}; writing it "
                              "would destroy it: give another file")
        if real in seen:
            raise OutputError(f"{option} {_show(os.fspath(path))}: the same file as {seen[real]}; give each output "
                              "its own file")
        seen[real] = option


def check_output_file(path: str | os.PathLike[str], option: str = "--json") -> None:
    """Refuse a single-file output target that cannot be replaced by a regular file.

    Refused: device nodes, FIFOs, sockets, directories, symlinks to any of
    these, anything under ``/proc``, ``/sys`` or ``/dev`` (by its written or
    resolved path), and a path whose parent is not a directory.  A missing file
    is fine, and ``"-"`` (standard output) is allowed: the caller writes it.

    Parameters
    ----------
    path : str or os.PathLike
        The path given on the command line.
    option : str
        The option the path came from, quoted in the error message.

    Raises
    ------
    OutputError
        With a message ``"<option> <path>: is a FIFO (named pipe); ..."``.

    Examples
    --------
    >>> check_output_file("-")
    >>> check_output_file("/dev/null")
    Traceback (most recent call last):
    ...
    qft.outdir.OutputError: --json /dev/null: refusing to write under /dev; give a path to a regular file
    """
    p = os.fspath(path)
    if p == "-":
        return
    _check_file_target(p, option)


def _write_fd(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], option: str = "output file") -> Iterator[str]:
    """Yield a temporary path next to ``path``; rename it over ``path`` on success.

    The folder of ``path`` is created if missing.  If the block raises, the
    temporary file is removed and ``path`` is untouched.

    Parameters
    ----------
    path : str or os.PathLike
        Target file.  ``"-"`` is an ordinary file name here.
    option : str
        How to name the target in error messages (``"--json"``).

    Yields
    ------
    str
        A new empty file in the same folder, with the suffix of ``path`` and
        mode ``0o666 & ~umask``; write it (or replace it) inside the block.

    Raises
    ------
    OutputError
        ``path`` is a device, FIFO, socket, folder or under ``/proc``,
        ``/sys``, ``/dev``; or an ``OSError`` occurred while writing (disk
        full, no permission).  ``OutputError`` is an ``OSError``.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     target = os.path.join(d, "out.txt")
    ...     with atomic_path(target) as tmp:
    ...         with open(tmp, "w") as fh:
    ...             _ = fh.write("done\\n")
    ...     Path(target).read_text()
    'done\\n'
    """
    path = os.fspath(path)
    _check_file_target(path, option)
    folder = os.path.dirname(os.path.abspath(path))
    tmp = None
    try:
        os.makedirs(folder, exist_ok=True)
        fd, tmp = create_temp_file(folder, prefix=".tmp-", suffix=os.path.splitext(path)[1])
        os.close(fd)
        yield tmp
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"{option} {_show(path)}: cannot write: {exc.strerror or exc}") from exc
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def write_file_atomic(path: str | os.PathLike[str], text: str, option: str = "--json") -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically, or to standard output for ``"-"``.

    The target is checked with :func:`check_output_file`, the text written to
    a temporary file in the same folder (mode ``0o666 & ~umask``), flushed to
    disk and renamed over ``path``.  A reader sees the old file or the new
    one, never a part.  A symlink at ``path`` is replaced by the file, not
    written through.  Missing parent folders are created.

    Parameters
    ----------
    path : str or os.PathLike
        Target file, or ``"-"`` for standard output.
    text : str
        The whole content.
    option : str
        The option the path came from, quoted in error messages.

    Raises
    ------
    OutputError
        The target is refused or cannot be written (the message names ``option``).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_file_atomic(os.path.join(d, "r.json"), "{}\\n")
    ...     Path(os.path.join(d, "r.json")).read_text()
    '{}\\n'
    """
    import sys

    p = os.fspath(path)
    if p == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    with atomic_path(p, option) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_TRUNC | os.O_CLOEXEC)
        try:
            _write_fd(fd, text.encode("utf-8"))
            os.fsync(fd)
        finally:
            os.close(fd)


# ----------------------------------------------------------------------------- signals

_defer_depth = 0
_pending_signal: int | None = None


def _raise_for(signum: int) -> None:
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise SystemExit(128 + signum)


def _handler(signum: int, frame: object) -> None:
    global _pending_signal
    if _defer_depth > 0:
        if _pending_signal is None:
            _pending_signal = signum
        return
    _raise_for(signum)


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """Hold back the signals of :func:`install_signal_handlers` until the block ends.

    Used around the commit and the clean-up of :class:`OutputDir` so that a
    Ctrl-C or SIGTERM cannot interrupt them half way; the first signal that
    arrived is raised (``KeyboardInterrupt`` or ``SystemExit(128 + signum)``)
    when the outermost block ends.  Without installed handlers (library use)
    this does nothing and Python's default ``KeyboardInterrupt`` still applies.

    Examples
    --------
    >>> with deferred_signals():
    ...     pass
    """
    global _defer_depth, _pending_signal
    _defer_depth += 1
    try:
        yield
    finally:
        _defer_depth -= 1
        if _defer_depth == 0 and _pending_signal is not None:
            signum, _pending_signal = _pending_signal, None
            _raise_for(signum)


def install_signal_handlers() -> bool:
    """Turn SIGTERM (and SIGHUP) into ``SystemExit(128 + signum)`` in the main thread.

    Python runs signal handlers in the main thread, so the exception unwinds
    the stack there and every ``with OutputDir(...)`` block discards its
    staging folder: SIGTERM exits with code 143, SIGHUP with 129.  SIGINT
    still raises ``KeyboardInterrupt`` (map it to exit 130).  All three are
    held back by :func:`deferred_signals`.  A signal the process inherited as
    ignored (``nohup``, a background job) stays ignored.

    Returns
    -------
    bool
        ``True`` if installed, ``False`` when not called from the main thread
        (signal handlers can only be set there).

    Examples
    --------
    >>> install_signal_handlers()
    True
    """
    if threading.current_thread() is not threading.main_thread():
        return False
    for signum in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
        current = signal.getsignal(signum)
        if current is signal.SIG_IGN:
            continue
        if signum == signal.SIGINT and current is not signal.default_int_handler:
            continue  # someone else (a debugger, a test runner) handles Ctrl-C
        signal.signal(signum, _handler)
    return True


def ignore_signals_from_now() -> None:
    """Ignore SIGINT, SIGTERM and SIGHUP from here on (main thread only).

    Called once a command's output is committed: an interrupt after that point
    would exit 130/143 although everything was written, and the exit codes
    130/143 promise that nothing was.  The command then finishes with its own
    exit code.
    """
    if threading.current_thread() is not threading.main_thread():
        return
    for signum in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
        if signal.getsignal(signum) is _handler:      # only where qft installed its own handler
            signal.signal(signum, signal.SIG_IGN)


# ----------------------------------------------------------------------------- names

def _split_name(name: str | os.PathLike[str], *, top: bool = True) -> tuple[str, ...]:
    """Validate a relative output name; return its components."""
    if isinstance(name, os.PathLike):
        name = os.fspath(name)
    if not isinstance(name, str):
        raise TypeError(f"output name must be str, not {type(name).__name__}")
    if not name:
        raise ValueError("output name is empty")
    if any(_needs_escape(ord(c)) or c in "\n\t" for c in name):
        raise ValueError(f"output name {escape_control(name)!r} contains a control character")
    if name.startswith("/"):
        raise ValueError(f"output name {name!r} is absolute; give a name relative to the output folder")
    parts = tuple(name.split("/"))
    for part in parts:
        if part in ("", ".", ".."):
            raise ValueError(f"output name {name!r} has an empty, '.' or '..' component")
    if top and parts[0].startswith(_RESERVED_PREFIXES):
        raise ValueError(f"output name {name!r} is reserved for qft's own bookkeeping")
    return parts


# ----------------------------------------------------------------------------- output folder

class _Tree:
    """Writers shared by :class:`OutputDir` and :class:`OutputSubdir`."""

    def _root(self) -> OutputDir:
        raise NotImplementedError

    def _prefix(self) -> tuple[str, ...]:
        raise NotImplementedError

    def _stage(self, name: str | os.PathLike[str]) -> str:
        parts = self._prefix() + _split_name(name, top=not self._prefix())
        root = self._root()
        staging = root._require_open()
        path = os.path.join(staging, *parts)
        try:
            os.makedirs(os.path.dirname(path), exist_ok=True)
        except OSError as exc:
            raise root._error(f"cannot stage {'/'.join(parts)}: {exc.strerror or exc}") from exc
        return path

    def path(self, name: str | os.PathLike[str]) -> str:
        """Staging path for ``name`` (relative, ``/``-separated) for a writer such as ``savefig``.

        The parent folders are created.  The file moves to ``DIR/name`` when
        the block ends without an exception; nothing is written there before.

        Parameters
        ----------
        name : str
            Relative name, no ``..``, no absolute path, no control characters.

        Returns
        -------
        str
            Absolute path inside the staging folder.

        Raises
        ------
        ValueError
            ``name`` is not a safe relative name.
        """
        return self._stage(name)

    def write_bytes(self, name: str | os.PathLike[str], data: bytes) -> str:
        """Stage ``data`` as ``name``; return the staging path (see :meth:`path`)."""
        path = self._stage(name)
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
            try:
                _write_fd(fd, bytes(data))
            finally:
                os.close(fd)
        except OSError as exc:
            raise self._root()._error(f"cannot write {os.fspath(name)}: {exc.strerror or exc}") from exc
        return path

    def write_text(self, name: str | os.PathLike[str], text: str) -> str:
        """Stage ``text`` (UTF-8, ``\\n`` line ends) as ``name``; return the staging path."""
        return self.write_bytes(name, text.encode("utf-8"))

    def subdir(self, name: str | os.PathLike[str]) -> OutputSubdir:
        """A view of the subfolder ``name``: the same writers, names relative to it.

        The view is path-like (``os.path.join(out.subdir("time"), "a.png")``
        is a staging path), so code that takes a folder path works unchanged.
        """
        parts = self._prefix() + _split_name(name, top=not self._prefix())
        sub = OutputSubdir(self._root(), parts)
        try:
            os.makedirs(os.fspath(sub), exist_ok=True)
        except OSError as exc:
            raise self._root()._error(f"cannot stage {'/'.join(parts)}/: {exc.strerror or exc}") from exc
        return sub

    def __fspath__(self) -> str:
        return os.path.join(self._root()._require_open(), *self._prefix())


class OutputSubdir(_Tree):
    """A subfolder of an :class:`OutputDir`; made by :meth:`OutputDir.subdir`."""

    def __init__(self, root: OutputDir, parts: tuple[str, ...]) -> None:
        self._root_dir = root
        self._parts = parts

    def _root(self) -> OutputDir:
        return self._root_dir

    def _prefix(self) -> tuple[str, ...]:
        return self._parts

    @property
    def target(self) -> str:
        """Final location of this subfolder (for messages)."""
        return os.path.join(self._root_dir.target, *self._parts)

    def __repr__(self) -> str:
        return f"OutputSubdir({self.target!r})"


class OutputDir(_Tree):
    """Write a command's artefacts into ``path`` all together, or not at all.

    Parameters
    ----------
    path : str or os.PathLike
        The output folder (``--out DIR``); created with its parents if missing.
    command : str, optional
        Name of the command, recorded in the manifest.
    option : str
        The option the folder came from, quoted in error messages.

    Attributes
    ----------
    target : str
        ``path`` as given.
    written : list of str
        After a commit, the relative names moved into place (sorted).
    removed : list of str
        After a commit, the stale files of the previous run that were deleted.

    Notes
    -----
    Entering takes the lock ``DIR/.qft.lock`` and creates the staging folder;
    leaving without an exception commits (see the module docstring), leaving
    with any exception -- ``KeyboardInterrupt`` and ``SystemExit`` included --
    or after :meth:`abort` discards the staging folder and changes nothing.
    So call ``sys.exit`` after the block, not inside it.  The object is
    path-like: ``os.fspath(out)`` is the staging folder while the block runs.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as d:
    ...     with OutputDir(os.path.join(d, "run"), command="demo") as out:
    ...         _ = out.write_text("summary.txt", "ok\\n")
    ...         _ = out.subdir("time").write_text("time.json", "{}\\n")
    ...     sorted(out.written)
    ['summary.txt', 'time/time.json']
    """

    def __init__(self, path: str | os.PathLike[str], command: str | None = None, *,
                 option: str = "--out", inputs: tuple = ()) -> None:
        self.target = os.fspath(path)
        self.command = command
        self.option = option
        #: the run's input files: never replaced nor deleted as an earlier run's output (exit 2 instead)
        self.inputs = tuple(os.fspath(p) for p in inputs if p is not None and os.fspath(p) != "-")
        self.written: list[str] = []
        self.removed: list[str] = []
        self._lock_fd: int | None = None
        self._staging: str | None = None
        self._state = "new"

    def _root(self) -> OutputDir:
        return self

    def _prefix(self) -> tuple[str, ...]:
        return ()

    def __repr__(self) -> str:
        return f"OutputDir({self.target!r}, state={self._state!r})"

    def _error(self, what: str) -> OutputError:
        return OutputError(f"{self.option} {_show(self.target)}: {what}")

    def _require_open(self) -> str:
        if self._state != "open" or self._staging is None:
            raise self._error(f"the output folder is {self._state}; write inside the with block")
        return self._staging

    # -- enter ------------------------------------------------------------------------

    def __enter__(self) -> OutputDir:
        if self._state != "new":
            raise self._error("an OutputDir can be entered once")
        self._check_target()
        self._check_inputs(self._read_manifest())
        self._lock()
        try:
            self._remove_leftovers()
            self._staging = tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=self.target)
        except OSError as exc:
            self._unlock()
            raise self._error(f"cannot create the staging folder: {exc.strerror or exc}") from exc
        except BaseException:
            self._unlock()
            raise
        self._state = "open"
        return self

    def _check_target(self) -> None:
        p = self.target
        if not p:
            raise OutputError(f"{self.option}: the output folder path is empty")
        root = _under_forbidden_root(p)
        if root is not None:
            raise self._error(f"refusing to write under {root}; give a directory for the outputs")
        try:
            st = os.lstat(p)
        except (FileNotFoundError, NotADirectoryError):
            st = None
        except OSError as exc:
            raise self._error(f"cannot inspect the path: {exc.strerror}") from exc
        if st is not None:
            if stat.S_ISLNK(st.st_mode):
                try:
                    target = os.stat(p)
                except OSError:
                    raise self._error("is a dangling symlink; give a directory for the outputs") from None
                if not stat.S_ISDIR(target.st_mode):
                    raise self._error(f"is a symlink to {_kind(target.st_mode)}, not a directory")
            elif not stat.S_ISDIR(st.st_mode):
                raise self._error(f"exists and is {_kind(st.st_mode)}, not a directory")
        self._created = st is None
        try:
            os.makedirs(p, exist_ok=True)
        except OSError as exc:
            raise self._error(f"cannot be created: {exc.strerror or exc}") from exc

    def _lock(self) -> None:
        lock_path = os.path.join(self.target, LOCK_NAME)
        flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
        try:
            fd = os.open(lock_path, flags, 0o666)
        except OSError as exc:
            raise self._error(f"cannot create the lock file {LOCK_NAME}: {exc.strerror or exc}") from exc
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise self._error(f"{LOCK_NAME} is not a regular file; remove it")
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise self._error("another qft run is writing here (lock held); wait for it to finish "
                              "or give another output folder") from None
        except BaseException:
            os.close(fd)
            raise
        self._lock_fd = fd

    def _unlock(self) -> None:
        # Closing the descriptor releases the flock; the lock file stays (unlinking it races).
        if self._lock_fd is not None:
            fd, self._lock_fd = self._lock_fd, None
            os.close(fd)

    def _remove_leftovers(self) -> None:
        """Staging folders and temporary files of runs that died (we hold the lock)."""
        with os.scandir(self.target) as it:
            for entry in it:
                if entry.name.startswith(STAGING_PREFIX) and entry.is_dir(follow_symlinks=False):
                    shutil.rmtree(entry.path, ignore_errors=True)
                elif entry.name.startswith(_TMP_PREFIX) and entry.is_file(follow_symlinks=False):
                    with contextlib.suppress(OSError):
                        os.unlink(entry.path)

    # -- exit -------------------------------------------------------------------------

    def abort(self) -> None:
        """Discard everything staged so far; the block's end then writes nothing."""
        if self._state != "open":
            return
        with deferred_signals():
            self._state = "aborted"
            self._discard()

    def _discard(self) -> None:
        if self._staging is not None:
            shutil.rmtree(self._staging, ignore_errors=True)
            self._staging = None

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        with deferred_signals():
            try:
                if self._state == "open" and exc_type is None:
                    self._commit()
                    self._state = "committed"
                elif self._state == "open":
                    self._state = "aborted"
            finally:
                if self._state != "committed" and self._state != "aborted":
                    self._state = "failed"
                self._discard()
                self._unlock()
                if self._state != "committed" and getattr(self, "_created", False):
                    # a folder this run created and wrote nothing into: leave no trace of the failed run
                    with contextlib.suppress(OSError):
                        os.unlink(os.path.join(self.target, LOCK_NAME))
                        os.rmdir(self.target)
                if self._state == "committed":
                    # the output is in place: an interrupt that arrived during the commit, or comes later,
                    # must not exit 130/143 ("nothing written"); the command finishes with its own code
                    global _pending_signal
                    _pending_signal = None
                    ignore_signals_from_now()

    # -- commit -----------------------------------------------------------------------

    def _staged_files(self) -> list[str]:
        assert self._staging is not None
        found: list[str] = []

        def walk(folder: str, rel: str) -> None:
            with os.scandir(folder) as it:
                for entry in it:
                    name = f"{rel}{entry.name}"
                    if entry.is_dir(follow_symlinks=False):
                        walk(entry.path, name + "/")
                    elif not entry.name.startswith(".tmp-"):  # an unfinished io.atomic_path temp
                        found.append(name)

        walk(self._staging, "")
        return sorted(found)

    def _read_manifest(self) -> set[str]:
        try:
            fd = os.open(os.path.join(self.target, MANIFEST_NAME), os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
        except OSError:
            return set()
        try:
            raw = os.read(fd, _MANIFEST_MAX_BYTES + 1)
        except OSError:
            return set()
        finally:
            os.close(fd)
        try:
            data = json.loads(raw.decode("utf-8"))
            files = data["files"]
        except (ValueError, KeyError, TypeError):
            return set()  # not ours or damaged: delete nothing
        if len(raw) > _MANIFEST_MAX_BYTES or not isinstance(files, list):
            return set()
        good = set()
        for f in files:
            try:
                good.add("/".join(_split_name(f)))
            except (TypeError, ValueError):
                continue
        return good

    def _write_manifest(self, files: list[str], state: str) -> None:
        data = {
            "format": "qft-output-manifest",
            "version": 1,
            "command": self.command,
            "created_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "state": state,
            "files": sorted(files),
        }
        text = json.dumps(data, indent=2) + "\n"
        fd, tmp = create_temp_file(self.target, prefix=_TMP_PREFIX, suffix=".json")
        try:
            try:
                _write_fd(fd, text.encode("utf-8"))
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, os.path.join(self.target, MANIFEST_NAME))
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise

    def _preflight(self, new: list[str], stale: set[str]) -> None:
        """Refuse, before changing anything, names that cannot be moved into place."""
        for rel in new:
            parts = rel.split("/")
            for i in range(1, len(parts) + 1):
                sub = "/".join(parts[:i])
                try:
                    st = os.lstat(os.path.join(self.target, *parts[:i]))
                except FileNotFoundError:
                    break
                last = i == len(parts)
                if last:
                    if stat.S_ISDIR(st.st_mode):
                        raise self._error(f"cannot write {rel}: a directory of that name exists")
                elif not stat.S_ISDIR(st.st_mode) and sub not in stale:
                    what = "a symlink" if stat.S_ISLNK(st.st_mode) else _kind(st.st_mode)
                    raise self._error(f"cannot write {rel}: {sub} is {what}, not a directory")

    def _inputs_inside(self) -> dict[str, str]:
        """``{name relative to the folder: the input as given}`` for the inputs that lie in the output folder."""
        out: dict[str, str] = {}
        try:
            root = os.path.realpath(self.target)
        except OSError:
            return out
        for p in self.inputs:
            rel = os.path.relpath(os.path.realpath(p), root)
            if not rel.startswith(os.pardir) and not os.path.isabs(rel):
                out["/".join(rel.split(os.sep))] = p
        return out

    def _check_inputs(self, names) -> None:
        """Refuse a run that would replace or delete one of its own inputs (``names``: files it would touch)."""
        inside = self._inputs_inside()
        hit = sorted(n for n in inside if n in set(names))
        if hit:
            raise self._error(f"holds the input {_show(inside[hit[0]])}, which this run would replace or delete "
                              "(an earlier run's output there); write into another folder, or copy the input out")

    def _commit(self) -> None:
        new = self._staged_files()
        old = self._read_manifest()
        self._check_inputs(set(new) | old)
        stale = old - set(new)
        self._preflight(new, stale)
        root_fd = os.open(self.target, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
        dirs: dict[tuple[str, ...], int] = {(): root_fd}
        moved = 0
        try:
            # 1. the manifest lists old and new files, so a run killed below is cleaned up next time
            self._write_manifest(sorted(old | set(new)), "committing")
            # 2. stale outputs of the previous run
            removed = []
            for rel in sorted(stale):
                if self._unlink(dirs, rel):
                    removed.append(rel)
            self._prune(dirs, stale)
            # 3. new files, one rename each
            for rel in new:
                src = os.path.join(self._staging or "", *rel.split("/"))
                with contextlib.suppress(OSError):  # a staged symlink or special file has nothing to sync
                    fd = os.open(src, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
                    try:
                        os.fsync(fd)
                    finally:
                        os.close(fd)
                parts = rel.split("/")
                parent = self._open_dir(dirs, tuple(parts[:-1]), create=True)
                os.replace(src, parts[-1], dst_dir_fd=parent)
                moved += 1
            for fd in dirs.values():
                with contextlib.suppress(OSError):
                    os.fsync(fd)
            # 4. the manifest of this run
            self._write_manifest(new, "complete")
            os.fsync(root_fd)
        except OSError as exc:
            raise self._error(f"commit failed after {moved} of {len(new)} files: {exc.strerror or exc}; "
                              f"{MANIFEST_NAME} lists them, so the next run cleans up") from exc
        finally:
            for fd in dirs.values():
                os.close(fd)
        self.written = new
        self.removed = removed

    def _open_dir(self, dirs: dict[tuple[str, ...], int], parts: tuple[str, ...], create: bool) -> int:
        """Descriptor of ``DIR/parts``, never following a symlink below DIR."""
        if parts in dirs:
            return dirs[parts]
        parent = self._open_dir(dirs, parts[:-1], create)
        try:
            fd = os.open(parts[-1], _DIR_FLAGS, dir_fd=parent)
        except FileNotFoundError:
            if not create:
                raise
            with contextlib.suppress(FileExistsError):
                os.mkdir(parts[-1], 0o777, dir_fd=parent)
            fd = os.open(parts[-1], _DIR_FLAGS, dir_fd=parent)
        dirs[parts] = fd
        return fd

    def _unlink(self, dirs: dict[tuple[str, ...], int], rel: str) -> bool:
        parts = tuple(rel.split("/"))
        try:
            parent = self._open_dir(dirs, parts[:-1], create=False)
            st = os.lstat(parts[-1], dir_fd=parent)
        except OSError:
            return False  # gone already, or a parent is now a symlink or a file: leave it
        if stat.S_ISDIR(st.st_mode):
            return False  # the manifest lists files only; a directory here is not ours
        os.unlink(parts[-1], dir_fd=parent)
        return True

    def _prune(self, dirs: dict[tuple[str, ...], int], stale: set[str]) -> None:
        """Remove folders left empty by deleting stale files (deepest first)."""
        candidates = set()
        for rel in stale:
            parts = tuple(rel.split("/"))
            for i in range(1, len(parts)):
                candidates.add(parts[:i])
        for parts in sorted(candidates, key=len, reverse=True):
            parent = dirs.get(parts[:-1])
            if parent is None:
                continue
            with contextlib.suppress(OSError):  # not empty, or not there: keep it
                os.rmdir(parts[-1], dir_fd=parent)
                fd = dirs.pop(parts, None)
                if fd is not None:
                    os.close(fd)
