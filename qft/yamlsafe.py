"""Reading spec files safely: capped, strictly UTF-8, and a YAML loader with limits.

A spec file is a small, hand-written text file.  Anything else (a directory,
a FIFO, a device, a huge or binary file, a YAML alias bomb, a document nested
thousands of levels deep) is refused quickly with a :class:`SpecError` that
names the file, and the line and column where it can.

Example
-------
>>> load_yaml("qft: 1\\nname: demo\\n", "spec.yaml")
{'qft': 1, 'name': 'demo'}
"""

from __future__ import annotations

import codecs
import errno
import os
import reprlib
import stat

import yaml

from .errors import SpecError
from .limits import MAX_SPEC_BYTES, MAX_YAML_ALIASES, MAX_YAML_DEPTH, MAX_YAML_NODES

__all__ = ["read_text_capped", "load_yaml", "short", "SafeSpecLoader"]

_REPR = reprlib.Repr()
_REPR.maxstring = 80
_REPR.maxother = 80
_REPR.maxlong = 40
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 6
_REPR.maxlevel = 3


def short(value, limit: int = 60) -> str:
    """``repr(value)`` cut to about ``limit`` characters, never building a huge string.

    Safe for any value a YAML file can hold: huge integers (whose ``repr``
    Python refuses beyond 4300 digits), long strings and big containers.

    Example
    -------
    >>> short("x" * 1000, 20)
    "'xxxxxxxxxxxxxxx...' (1000 characters)"
    """
    if isinstance(value, int) and not isinstance(value, bool):
        bits = value.bit_length()
        if bits > 200:
            return f"an integer of about {int(bits * 0.30103) + 1} digits"
    if isinstance(value, str) and len(value) > limit:
        return repr(value[: max(limit - 5, 1)])[:-1] + f"...' ({len(value)} characters)"
    try:
        text = _REPR.repr(value)
    except (ValueError, RecursionError, TypeError):   # pragma: no cover - defensive
        text = f"<{type(value).__name__}>"
    if len(text) > limit:
        text = text[: max(limit - 3, 1)] + "..."
    return text


def read_text_capped(path, what: str = "spec file", max_bytes: int = MAX_SPEC_BYTES) -> str:
    """The text of a regular file of at most ``max_bytes`` bytes, decoded strictly as UTF-8.

    The file is opened non-blocking and checked with ``fstat`` before any
    read, so a FIFO, socket or device is refused at once (a FIFO without a
    writer never blocks).  A leading UTF-8 byte-order mark is dropped.

    Raises
    ------
    SpecError
        Naming ``path`` and ``what``: not a regular file, too big, not UTF-8.
    """
    name = os.fspath(path)
    try:
        fd = os.open(name, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        if exc.errno == errno.EISDIR:
            raise SpecError(f"{name}: cannot read {what}: it is a directory, not a file") from None
        raise SpecError(f"{name}: cannot read {what}: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode)
                    else "a socket" if stat.S_ISSOCK(st.st_mode)
                    else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "not a regular file")
            raise SpecError(f"{name}: cannot read {what}: it is {kind}, not a regular file")
        if st.st_size > max_bytes:
            raise SpecError(f"{name}: the {what} is {st.st_size} bytes; the limit is {_size(max_bytes)} "
                            f"(a spec is a short hand-written text; anything bigger is not one)")
        chunks, total = [], 0
        while True:
            try:
                chunk = os.read(fd, 65536)
            except BlockingIOError:     # pragma: no cover - regular files never block
                break
            if not chunk:
                break
            total += len(chunk)
            if total > max_bytes:       # the file grew while we read it
                raise SpecError(f"{name}: the {what} is more than {_size(max_bytes)}, the limit")
            chunks.append(chunk)
    except OSError as exc:
        raise SpecError(f"{name}: cannot read {what}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    return decode_utf8(b"".join(chunks), name, what)


def _size(n: int) -> str:
    return f"{n / 1048576:g} MiB" if n >= 1048576 else f"{n} bytes"


def decode_utf8(data: bytes, name: str = "<input>", what: str = "spec file") -> str:
    """``data`` decoded strictly as UTF-8 (a leading BOM dropped); UTF-16/32 and binary are refused."""
    if data.startswith((codecs.BOM_UTF32_LE, codecs.BOM_UTF32_BE)):
        raise SpecError(f"{name}: the {what} is UTF-32; save it as UTF-8")
    if data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        raise SpecError(f"{name}: the {what} is UTF-16 (or binary); save it as UTF-8")
    if b"\x00" in data:
        raise SpecError(f"{name}: the {what} holds NUL bytes: it is UTF-16 (or binary); save it as UTF-8")
    if data.startswith(codecs.BOM_UTF8):
        data = data[len(codecs.BOM_UTF8):]
    try:
        return data.decode("utf-8", errors="strict")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise SpecError(f"{name}:{line}:{col}: the {what} is not valid UTF-8 (byte {data[exc.start]:#04x}); "
                        "save it as UTF-8") from None


class _Refused(yaml.YAMLError):
    """A limit of :class:`SafeSpecLoader` was hit (carries a mark for the message)."""

    def __init__(self, message, mark=None):
        super().__init__(message)
        self.message, self.mark = message, mark


class SafeSpecLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with limits: duplicate keys, aliases, expanded size and depth.

    - a mapping key given twice is an error (YAML says keys are unique;
      PyYAML silently keeps the last one);
    - at most :data:`~qft.limits.MAX_YAML_ALIASES` alias uses, and at most
      :data:`~qft.limits.MAX_YAML_NODES` nodes counting every alias expanded,
      so a "billion laughs" document is refused while it is being composed;
    - at most :data:`~qft.limits.MAX_YAML_DEPTH` levels of nesting, checked
      before the (recursive) composer goes deeper.
    """

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0
        self._expanded = 0
        self._size = {}
        self.last_mark = None

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            self._aliases += 1
            if self._aliases > MAX_YAML_ALIASES:
                raise _Refused(f"more than {MAX_YAML_ALIASES} alias uses (*name); a spec needs few or none",
                               event.start_mark)
            node = super().compose_node(parent, index)
            self._count(self._size.get(id(node), 1), event.start_mark)
            return node
        self._depth += 1
        if self._depth > MAX_YAML_DEPTH:
            raise _Refused(f"nested more than {MAX_YAML_DEPTH} levels deep", self.peek_event().start_mark)
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if isinstance(node, yaml.SequenceNode):
            size = 1 + sum(self._size.get(id(n), 1) for n in node.value)
        elif isinstance(node, yaml.MappingNode):
            size = 1 + sum(self._size.get(id(k), 1) + self._size.get(id(v), 1) for k, v in node.value)
        else:
            size = 1
            self._count(1, getattr(node, "start_mark", None))
        self._size[id(node)] = size
        return node

    def _count(self, n, mark):
        self._expanded += n
        if self._expanded > MAX_YAML_NODES:
            raise _Refused(f"the document expands to more than {MAX_YAML_NODES} values (aliases counted "
                           "expanded): refused as an alias bomb or not a spec", mark)

    def construct_object(self, node, deep=False):
        self.last_mark = node.start_mark      # for errors the constructors raise without a mark
        return super().construct_object(node, deep=deep)

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for key_node, _ in node.value:
                if not isinstance(key_node, yaml.ScalarNode) or key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.setdefault(key, key_node)
                except TypeError:
                    continue            # unhashable: the base constructor reports it
                if first is not key_node:
                    raise _Refused(f"duplicate key {short(key)} (first given on line {first.start_mark.line + 1})",
                                   key_node.start_mark)
        return super().construct_mapping(node, deep=deep)



def load_yaml(text: str, source: str = "<spec>"):
    """Parse YAML ``text`` with :class:`SafeSpecLoader`; every failure is a :class:`SpecError`.

    The message names ``source`` and the line and column of the problem.
    """
    loader = None
    try:
        loader = SafeSpecLoader(text)
        return loader.get_single_data()
    except yaml.reader.ReaderError as exc:
        pos = exc.position
        line = text.count("\n", 0, pos) + 1
        col = pos - (text.rfind("\n", 0, pos) + 1) + 1
        raise SpecError(f"{source}:{line}:{col}: not valid YAML: the character U+{exc.character:04X} is not "
                        "allowed (control characters other than tab and newline)") from None
    except _Refused as exc:
        raise SpecError(f"{_where(source, exc.mark)}: {exc.message}") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        what = " ".join(x for x in (exc.context, exc.problem) if x)
        raise SpecError(f"{_where(source, mark)}: not valid YAML: {what}") from None
    except yaml.YAMLError as exc:
        raise SpecError(f"{source}: not valid YAML: {_clip(str(exc))}") from None
    except RecursionError:
        raise SpecError(f"{source}: not valid YAML: nested too deeply") from None
    except (ValueError, OverflowError, TypeError) as exc:
        # e.g. an integer of more than 4300 digits, a malformed timestamp or !!binary
        mark = loader.last_mark if loader is not None else None
        raise SpecError(f"{_where(source, mark)}: not a valid value: {_clip(str(exc))}") from None
    finally:
        if loader is not None:
            loader.dispose()


def _clip(text, limit=200):
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _where(source, mark):
    if mark is None:
        return str(source)
    return f"{source}:{mark.line + 1}:{mark.column + 1}"
