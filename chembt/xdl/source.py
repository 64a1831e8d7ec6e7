"""Reading an XDL file safely: bytes in, an lxml tree and exact positions out.

XDL files come from chemists, colleagues and language models; the reader must survive any
of them. It refuses what cannot be XDL before lxml sees it (a directory, an empty or
binary file, a file too large, DTDs and entity declarations, which XDL never needs and
which are how entity bombs and external-entity attacks arrive), parses with a hardened
lxml parser (no entities resolved, no network, no huge-tree mode, bounded depth) and
reports every problem as a Diagnostic with file, line and column.

lxml only knows the line where a start tag *ends*; chemists look for the line where it
starts. :class:`Source` therefore scans the text once for start tags and answers the
line and column of each element and of each attribute.
"""

from __future__ import annotations

import bisect
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from chembt.errors import Diagnostic, InputError, Location

MAX_BYTES = 4 * 1024 * 1024  # the largest real XDL files are a few tens of kB
MAX_DEPTH = 64  # XDL nests at most XDL > Synthesis > Procedure > section > Repeat > ... ~10

_DECLARED_ENCODING = re.compile(rb"^\s*<\?xml[^>]*encoding\s*=\s*[\"']([A-Za-z0-9._\-]+)[\"']")
_MARKUP = re.compile(
    r"<!--.*?(?:-->|\Z)|<!\[CDATA\[.*?(?:\]\]>|\Z)|<\?.*?(?:\?>|\Z)|<!.*?(?:>|\Z)|<([A-Za-z_][\w.\-:]*)",
    re.S,
)


def _hardened_parser() -> etree.XMLParser:
    """An lxml parser that resolves nothing, fetches nothing and keeps its size limits."""
    return etree.XMLParser(
        resolve_entities=False,
        no_network=True,
        huge_tree=False,
        load_dtd=False,
        dtd_validation=False,
        remove_blank_text=False,
        remove_comments=False,
        collect_ids=False,
    )


@dataclass
class Source:
    """One XDL document: its name, its text and the positions of its start tags."""

    name: str
    text: str
    root: etree._Element
    _positions: dict = field(default_factory=dict, repr=False)
    _line_starts: list = field(default_factory=list, repr=False)

    def location(self, element: etree._Element | None = None, attribute: str | None = None) -> Location:
        """File, line and column of an element's start tag (or of one of its attributes)."""
        if element is None:
            return Location(self.name)
        offset = self._positions.get(element)
        if offset is None:
            return Location(self.name, getattr(element, "sourceline", None))
        if attribute is not None:
            end = _tag_end(self.text, offset)
            match = re.compile(r"(?<![\w.\-:])" + re.escape(attribute) + r"\s*=").search(self.text, offset, end)
            if match:
                offset = match.start()
        return self._location_at(offset)

    def line(self, element: etree._Element) -> int | None:
        return self.location(element).line

    def _location_at(self, offset: int) -> Location:

        index = bisect.bisect_right(self._line_starts, offset) - 1
        return Location(self.name, index + 1, offset - self._line_starts[index] + 1)


def _tag_end(text: str, start: int) -> int:
    """Offset just past the '>' that closes the start tag beginning at ``start``."""
    quote = None
    for index in range(start, len(text)):
        char = text[index]
        if quote:
            if char == quote:
                quote = None
        elif char in "\"'":
            quote = char
        elif char == ">":
            return index + 1
    return len(text)


def _error(name: str, message: str, line: int | None = None, column: int | None = None) -> InputError:
    return InputError([Diagnostic(Location(name, line, column), message)])


def _line_column(data: bytes, offset: int) -> tuple[int, int]:
    line = data.count(b"\n", 0, offset) + 1
    column = offset - (data.rfind(b"\n", 0, offset) + 1) + 1
    return line, column


def read_bytes(path: str | os.PathLike) -> bytes:
    """The file's bytes, or an InputError that says why it cannot be an XDL file."""
    name = str(path)
    target = Path(path)
    try:
        if target.is_dir():
            raise _error(name, "is a directory, not an XDL file")
        if not target.exists():
            raise _error(name, "no such file")
        size = target.stat().st_size
        if size > MAX_BYTES:
            raise _error(name, f"file is {size} bytes; an XDL file is at most {MAX_BYTES} bytes")
        return target.read_bytes()
    except InputError:
        raise
    except OSError as exc:
        raise _error(name, f"cannot read the file: {exc.strerror or exc}") from None


def decode(data: bytes, name: str) -> tuple[str, bytes]:
    """The document's text and the bytes to give lxml; refuses binary and mis-encoded input."""
    if not data.strip():
        raise _error(name, "empty file: expected an XDL document starting with <Synthesis> or <XDL>", 1, 1)
    if len(data) > MAX_BYTES:
        raise _error(name, f"document is {len(data)} bytes; an XDL file is at most {MAX_BYTES} bytes")
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        try:
            text = data.decode("utf-16")
        except UnicodeDecodeError as exc:
            raise _error(name, f"not valid UTF-16 text ({exc.reason})") from None
        return _check_text(text, name), text.encode("utf-8")
    nul = data.find(b"\x00")
    if nul >= 0:
        line, column = _line_column(data, nul)
        raise _error(name, "binary data (a NUL byte), not XDL text", line, column)
    declared = _DECLARED_ENCODING.match(data)
    encoding = declared.group(1).decode("ascii").lower() if declared else "utf-8"
    try:
        text = data.decode("utf-8-sig" if encoding in ("utf-8", "utf8") else encoding)
    except LookupError:
        raise _error(name, f"unknown encoding {encoding!r} in the XML declaration", 1, 1) from None
    except UnicodeDecodeError as exc:
        line, column = _line_column(data, exc.start)
        raise _error(
            name,
            f"byte 0x{data[exc.start]:02x} is not valid {encoding.upper()} text: save the file as UTF-8",
            line,
            column,
        ) from None
    _check_text(text, name)
    return text, data


def _check_text(text: str, name: str) -> str:
    for match in re.finditer(r"<!(DOCTYPE|ENTITY)", text):
        line = text.count("\n", 0, match.start()) + 1
        column = match.start() - (text.rfind("\n", 0, match.start()) + 1) + 1
        raise _error(
            name,
            f"<!{match.group(1)}> is not allowed in XDL: document type and entity declarations are refused "
            "(they can fetch files or expand without bound)",
            line,
            column,
        )
    return text


def parse_source(data: bytes | str, name: str) -> Source:
    """Parse XDL bytes or text into a :class:`Source`; raises InputError on malformed XML."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    text, raw = decode(data, name)
    try:
        root = etree.fromstring(raw, _hardened_parser())
    except etree.XMLSyntaxError as exc:
        line, column = exc.position if exc.position else (exc.lineno, None)
        message = exc.msg or str(exc)
        message = re.sub(r",? line \d+, column \d+$", "", message)
        lines = text.rstrip().split("\n")
        at_end = (line or 0) > len(lines) or ((line or 0) == len(lines) and (column or 0) >= len(lines[-1]))
        if "Excessive depth" in message:
            message = f"elements are nested too deeply (more than {MAX_DEPTH} levels)"
        elif "Premature end of data" in message or (at_end and "mismatch" not in message):
            message = f"malformed XML: the document ends before its elements are closed (truncated?): {message}"
        else:
            message = f"malformed XML: {message}"
        raise _error(name, message, line or None, column or None) from None
    except ValueError as exc:  # lxml refuses some inputs (e.g. unicode with declarations)
        raise _error(name, f"malformed XML: {exc}") from None
    source = Source(name, text, root)
    source._line_starts = [0] + [m.end() for m in re.finditer("\n", text)]
    _check_depth(source)
    elements = [el for el in root.iter() if isinstance(el.tag, str)]
    starts = [m.start() for m in _MARKUP.finditer(text) if m.group(1)]
    if len(starts) == len(elements):
        source._positions = dict(zip(elements, starts))
    return source


def _check_depth(source: Source) -> None:
    stack = [(source.root, 1)]
    while stack:
        element, depth = stack.pop()
        if depth > MAX_DEPTH:
            loc = Location(source.name, element.sourceline)
            raise InputError([Diagnostic(loc, f"elements are nested too deeply (more than {MAX_DEPTH} levels)")])
        stack.extend((child, depth + 1) for child in element if isinstance(child.tag, str))
