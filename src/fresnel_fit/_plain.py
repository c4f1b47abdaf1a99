"""Blocks of rows that hold nothing but plain decimal numbers, parsed by numpy at once.

The reader's line-by-line checks (:mod:`fresnel_fit._read`) are exact but slow. A block of
whole lines whose bytes are only ASCII digits, signs, exponents, one decimal mark, the
delimiter and blanks is parsed here instead. Whatever :func:`plain_rows` returns is what the
line-by-line checks would have read from the block; where it cannot be sure (a cell numpy
refuses, a ragged row, a blank line of spaces, a non-finite value, both decimal marks,
comments, quotes, CR-only line ends beside LF) it returns None, and the caller reads the
block line by line, which finds the error and words it.
"""

from __future__ import annotations

import io
import warnings

import numpy as np

__all__ = ["block_mark", "plain_rows"]

_PLAIN = b"0123456789+-eE \t"
_DELIMITER = {",": b",", ";": b";", "\t": b"\t", "whitespace": b""}


def block_mark(block: bytes, delimiter: str, mark: str | None) -> tuple[str, int | None] | None:
    """The decimal mark of a block's numbers, and the offset where it is first seen when
    ``mark`` (the file's, None while undetected) is None; None if the block mixes marks.

    Only a block of plain numbers in which every column is read may resolve an undetected
    mark here: the line-by-line checks detect it from the first cell read that has one.
    """
    if delimiter == ",":  # decimal commas here are quoted cells: for the line-by-line reader
        return None if mark == "," else (".", None)
    comma, point = block.find(b","), block.find(b".")
    if comma >= 0 and point >= 0:
        return None
    found = "," if comma >= 0 else "." if point >= 0 else None
    if mark is None:
        return (found, max(comma, point)) if found else (".", None)
    return None if found not in (None, mark) else (mark, None)


def plain_rows(
    block: bytes, delimiter: str, mark: str, width: int, columns: list[int]
) -> tuple[np.ndarray, np.ndarray] | None:
    """The values of ``columns`` (rows, len(columns)) and the line of each row counted from
    0 within the block; None where the line-by-line checks must read it."""
    allowed = _PLAIN + _DELIMITER[delimiter] + (b"." if mark == "." else b",") + b"\n\r"
    if block.translate(None, allowed):
        return None
    text = _lf(block)
    if text is None:
        return None
    if mark == ",":
        text = text.replace(b",", b".")
    rows = _data_lines(text)
    if rows.size == 0:
        return None
    values = _loadtxt(text, delimiter)
    if values is None or values.shape != (rows.size, width):
        return None  # a ragged row, or a blank line of spaces that numpy skipped
    picked = values[:, columns]
    if not np.isfinite(picked).all():
        return None
    return picked, rows


def _lf(block: bytes) -> bytes | None:
    """The block with LF line ends: CRLF or CR-only throughout, not mixed with LF."""
    if b"\r" not in block:
        return block
    if block.count(b"\r") == block.count(b"\r\n"):
        return block.replace(b"\r\n", b"\n")
    return block.replace(b"\r", b"\n") if b"\n" not in block else None


def _data_lines(text: bytes) -> np.ndarray:
    """Lines (from 0) that are not empty; numpy skips the empty ones."""
    ends = text.count(b"\n")
    count = ends + (0 if text.endswith(b"\n") else 1)
    if b"\n\n" not in text and not text.startswith(b"\n"):
        return np.arange(count)
    at = np.flatnonzero(np.frombuffer(text, dtype=np.uint8) == ord("\n"))
    starts = np.concatenate([[0], at + 1])
    stops = np.concatenate([at, [len(text)]])
    return np.flatnonzero(stops > starts)


def _loadtxt(text: bytes, delimiter: str) -> np.ndarray | None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            values: np.ndarray = np.loadtxt(
                io.StringIO(text.decode("ascii")),
                delimiter=None if delimiter == "whitespace" else delimiter,
                comments=None,
                ndmin=2,
                dtype=np.float64,
            )
        except ValueError:
            return None
    return values
