"""A text file as blocks of whole lines, UTF-8 bytes, each with the number of its first line.

A large file is never held whole: it is checked in one pass (the checks and messages of
:func:`fresnel_fit._table.decode`), then read again block by block. Files in other encodings
(UTF-16, Latin-1, any ``encoding`` given) are rare and small: they are decoded whole, as
before, and re-encoded to UTF-8 in memory.
"""

from __future__ import annotations

import codecs
import hashlib
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from ._table import MeasurementError, decode

__all__ = ["BLOCK_BYTES", "Lines", "Source", "block_lines", "line_ends", "open_source"]

#: Bytes read at a time; a block holds whole lines, so one line longer than this makes a
#: longer block.
BLOCK_BYTES = 1 << 20
_LINE_END = re.compile(rb"\r\n|\r|\n")


@dataclass(frozen=True)
class Source:
    """A checked file: where its text starts (after a BOM) and how many lines it has."""

    path: Path
    start: int  # bytes of the file before its text (a UTF-8 byte-order mark)
    lines: int  # an upper bound on its rows
    digest: str  # SHA-256 of the file's bytes as checked: what a result was fitted to
    text: bytes | None = None  # the whole text as UTF-8, for files decoded whole

    def blocks(self) -> Iterator[tuple[int, bytes]]:
        """(number of the first line, whole lines) in file order."""
        if self.text is not None:
            yield from _numbered(_pieces_of(self.text))
            return
        with _open(self.path) as handle:
            handle.seek(self.start)
            yield from _numbered(_pieces(handle))


def line_ends(block: bytes) -> int:
    """How many line ends (LF, CRLF or CR) a block holds."""
    if b"\r" not in block:
        return block.count(b"\n")
    return block.count(b"\n") + block.count(b"\r") - block.count(b"\r\n")


def block_lines(number: int, block: bytes) -> Iterator[tuple[int, str, int]]:
    """(line number, line, offset just past its end) of each line of a block."""
    start = 0
    for match in _LINE_END.finditer(block):
        yield number, block[start : match.start()].decode("utf-8"), match.end()
        start, number = match.end(), number + 1
    if start < len(block):
        yield number, block[start:].decode("utf-8"), len(block)


def open_source(path: Path, encoding: str | None) -> Source:
    """The file checked as :func:`~fresnel_fit._table.decode` checks it, with its messages."""
    if encoding is not None or _starts_utf16(path):
        text = decode(path, encoding).encode("utf-8")
        with _open(path) as handle:
            digest = hashlib.sha256(handle.read()).hexdigest()
        return Source(path, 0, line_ends(text) + 1, digest, text)
    blank, nul, bad, ends = True, None, None, 0
    offset = 0
    hashed = hashlib.sha256()
    with _open(path) as handle:
        for block in _pieces(handle):
            hashed.update(block)
            if blank and block.strip():
                blank = False
            if nul is None and b"\x00" in block:
                nul = offset + block.index(0)
            if bad is None and not block.isascii():
                bad = _bad_utf8(block, offset)
            ends += line_ends(block)
            offset += len(block)
    if blank:
        raise MeasurementError(f"{path}: empty file")
    if nul is not None:
        raise MeasurementError(
            f"{path}: binary file (NUL byte at offset {nul}); UTF-16 text "
            "without a byte-order mark needs --encoding utf-16-le (or utf-16-be)"
        )
    if bad is not None:
        raise MeasurementError(
            f"{path}: not UTF-8 text (byte 0x{bad[1]:02x} at offset {bad[0]}); if it is "
            "Latin-1, give --encoding latin-1"
        )
    start = len(codecs.BOM_UTF8) if _head(path, 3) == codecs.BOM_UTF8 else 0
    if _blank_text(path, start):
        raise MeasurementError(f"{path}: empty file")
    return Source(path, start, ends + 1, hashed.hexdigest())


def _open(path: Path) -> BinaryIO:
    try:
        return path.open("rb")
    except OSError as error:
        raise MeasurementError(f"{path}: cannot read file ({error.strerror})") from None


def _head(path: Path, size: int) -> bytes:
    with _open(path) as handle:
        return handle.read(size)


def _starts_utf16(path: Path) -> bool:
    # Excel's "Unicode text" is UTF-16 with a byte-order mark.
    return _head(path, 2) in (codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)


def _bad_utf8(block: bytes, offset: int) -> tuple[int, int] | None:
    """(offset in the file, byte) of a block's first byte that is not UTF-8, if any."""
    try:
        block.decode("utf-8")
    except UnicodeDecodeError as error:
        return offset + error.start, block[error.start]
    return None


def _blank_text(path: Path, start: int) -> bool:
    """Whether the text is only (Unicode) blanks; read only as far as its first other."""
    with _open(path) as handle:
        handle.seek(start)
        for block in _pieces(handle):
            if block.decode("utf-8").strip():
                return False
    return True


def _cut(piece: bytes) -> int:
    """Where whole lines end in a piece: past its last line end, but a CR that ends the
    piece may be the first half of a CRLF, so it is left for the next."""
    return max(piece.rfind(b"\n"), piece.rfind(b"\r", 0, len(piece) - 1)) + 1


def _pieces(handle: BinaryIO) -> Iterator[bytes]:
    """The file as blocks of whole lines (the last block may end without a line end)."""
    pending: list[bytes] = []
    while piece := handle.read(BLOCK_BYTES):
        cut = _cut(piece)
        if cut == 0:
            pending.append(piece)
            continue
        yield b"".join([*pending, piece[:cut]])
        pending = [piece[cut:]] if cut < len(piece) else []
    if pending:
        yield b"".join(pending)


def _pieces_of(text: bytes) -> Iterator[bytes]:
    start = 0
    while start < len(text):
        end = start + BLOCK_BYTES
        cut = len(text) if end >= len(text) else start + _cut(text[start:end])
        if cut == start:  # one line longer than a block
            match = _LINE_END.search(text, end)
            cut = len(text) if match is None else match.end()
        yield text[start:cut]
        start = cut


def _numbered(blocks: Iterator[bytes]) -> Iterator[tuple[int, bytes]]:
    number = 1
    for block in blocks:
        yield number, block
        number += line_ends(block)


class Lines:
    """The lines of blocks one at a time (the header, read line by line), then the rest of
    the file as blocks again: the remainder of the block of the last line taken first."""

    def __init__(self, blocks: Iterator[tuple[int, bytes]]) -> None:
        self._blocks = blocks
        self._rest: tuple[int, bytes, int] | None = None  # (next line, its block, offset)

    def __iter__(self) -> Iterator[tuple[int, str]]:
        for number, block in self._blocks:
            for line_number, line, end in block_lines(number, block):
                self._rest = (line_number + 1, block, end)
                yield line_number, line
            self._rest = None

    def rest(self) -> Iterator[tuple[int, bytes]]:
        if self._rest is not None:
            number, block, end = self._rest
            if end < len(block):
                yield number, block[end:]
        yield from self._blocks
