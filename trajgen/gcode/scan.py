"""Byte-level passes over the whole program text: cleaning and the line-shape check.

Upper-casing, blank and comment removal and the check that every line is a sequence of
``letter [sign] number`` words run on bytes with ``bytes.translate`` and numpy, never a Python loop
per line.
"""

from __future__ import annotations

import re

import numpy as np

_SEMICOLON_COMMENT = re.compile(rb";[^\n]*")
_UPPER = bytes.maketrans(b"abcdefghijklmnopqrstuvwxyz", b"ABCDEFGHIJKLMNOPQRSTUVWXYZ")
# lines that start with '%' (tape framing) or '/' (block delete), found after a newline
_FRAMING = ((b"\n%", "'%' framing lines ignored"), (b"\n/", "block-deleted lines ('/') skipped"))
_PROGRAM_NUMBER_RE = re.compile(rb"^O\d+$", re.M)
_END_RE = re.compile(rb"M0*(?:30|2)(?![0-9.])")
_NONBLANK_RE = re.compile(rb"[^\n]")

_BAD, _LETTER, _DIGIT, _DOT, _SIGN, _NEWLINE = range(6)
_CLASS = bytearray(256)
_CLASS[ord("A"):ord("Z") + 1] = bytes([_LETTER]) * 26
_CLASS[ord("0"):ord("9") + 1] = bytes([_DIGIT]) * 10
_CLASS[ord(".")] = _DOT
_CLASS[ord("+")] = _CLASS[ord("-")] = _SIGN
_CLASS[ord("\n")] = _NEWLINE
_CLASS = bytes(_CLASS)
_PAIR_OK = bytearray(256)
for _a, _b in [(_LETTER, _DIGIT), (_LETTER, _DOT), (_LETTER, _SIGN),
               (_SIGN, _DIGIT), (_SIGN, _DOT),
               (_DIGIT, _DIGIT), (_DIGIT, _DOT), (_DIGIT, _LETTER), (_DIGIT, _NEWLINE),
               (_DOT, _DIGIT), (_DOT, _LETTER), (_DOT, _NEWLINE),
               (_NEWLINE, _LETTER), (_NEWLINE, _NEWLINE)]:
    _PAIR_OK[_a * 8 + _b] = 1
_PAIR_OK = bytes(_PAIR_OK)
_DIGITS = b"0123456789"
_SKELETON = bytes.maketrans(b"\n", b"\0")  # newline -> 0, letters stay (> 0)
_NUMBERS_ONLY = bytes.maketrans(b"ABCDEFGHIJKLMNOPQRSTUVWXYZ\n", b" " * 27)


def _drop_lines_starting(data: bytes, marker: bytes) -> bytes:
    """``data`` without the text of the lines that start with ``marker`` (newline + char)."""
    out = []
    i = 0
    while True:
        j = data.find(marker, i)
        if j < 0:
            out.append(data[i:])
            return b"".join(out)
        out.append(data[i:j + 1])
        k = data.find(b"\n", j + 1)
        i = len(data) if k < 0 else k


def _strip_comments(data: bytes) -> bytes:
    """Remove ``( )`` and ``;`` comments; leave a malformed one for the word check to report.

    Parenthesised comments go first, so a ``;`` inside one is part of it. A comment with no ``)``
    before the end of its line, or with a ``(`` inside, is put back untouched: the byte check then
    finds its ``(`` and the exact lexer explains it (unclosed or nested comment).
    """
    if b"(" in data:
        parts = data.split(b"(")
        out = [parts[0]]
        for piece in parts[1:]:
            close = piece.find(b")")
            newline = piece.find(b"\n")
            if close < 0 or 0 <= newline < close:
                out.append(b"(")
                out.append(piece)
            else:
                out.append(piece[close + 1:])
        data = b"".join(out)
    if b";" in data:
        data = _SEMICOLON_COMMENT.sub(b"", data)
    return data


def _byte_classes(data: bytes) -> np.ndarray:
    """Class of every byte of ``data`` (``bytes.translate`` is far faster than a numpy lookup)."""
    return np.frombuffer(data.translate(_CLASS), dtype=np.uint8)


def _first_bad_line(data: bytes, cls: np.ndarray) -> int | None:
    """0-based line of the first line that is not ``(letter [+-] number)*``, or None.

    ``data`` is the cleaned program (upper case, no blanks or comments) and ``cls`` its byte
    classes. A number is ``digits[.digits]`` or ``.digits``, a sign only directly after the
    letter. Each pair of neighbouring bytes is checked (with a newline before the start and after
    the end), then the two things pairs cannot see: a dot with no digit beside it, and two dots in
    one number.
    """
    if not data:
        return None
    c = np.empty(cls.size + 2, dtype=np.uint8)
    c[0] = c[-1] = _NEWLINE
    c[1:-1] = cls
    pair = (c[:-1] << 3) | c[1:]
    ok = np.frombuffer(pair.tobytes().translate(_PAIR_OK), dtype=np.uint8)
    bad = ok[:-1] == 0          # pair (byte i-1, byte i) is blamed on byte i,
    bad[-1] |= ok[-1] == 0      # the pair (last byte, end) on the last byte
    first = int(np.argmax(bad)) if bad.any() else None
    if b"." in data:
        dot = cls == _DOT
        lone = dot & (c[:-2] != _DIGIT) & (c[2:] != _DIGIT)
        if lone.any():
            k = int(np.argmax(lone))
            first = k if first is None else min(first, k)
        no_digits = data.translate(None, _DIGITS)   # two dots with only digits between
        k2 = no_digits.find(b"..")
        if k2 >= 0:
            line2 = no_digits.count(b"\n", 0, k2)
            line1 = None if first is None else data.count(b"\n", 0, first)
            return line2 if line1 is None else min(line1, line2)
    return None if first is None else data.count(b"\n", 0, first)

