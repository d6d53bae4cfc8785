"""Compiled short cuts of the byte passes: cleaning a program and reading its words.

The parser's own passes (:meth:`trajgen.gcode.parser._Parser._cleaned` and
:meth:`~trajgen.gcode.parser._Parser.words`, with :func:`trajgen.gcode.scan._first_bad_line`)
take about a dozen ``bytes.translate``, regular-expression and numpy passes over the text. Here
each is one loop over the bytes, compiled by numba. They are short cuts only: whatever a loop
does not read exactly as those passes do (a malformed line or comment, an O word, a bracket
expression) it hands back (None), and the caller takes the passes, which explain the error or
read the construct.
Without numba, or on a program shorter than :data:`MIN_BYTES`, the passes run as before; so
they do, until the loops are loaded, on a program shorter than :data:`COLD_MIN_BYTES` (importing
numba and loading the compiled loops from its disk cache costs about 1 s of CPU once per process,
which a program of 25 MB or so pays back: they save about 25 ms a MB).

A value is read as an exact integer mantissa ``m`` (at most 2**53) over an exact power of ten
``10**k`` (``k <= 22``); one IEEE division of two exact doubles is correctly rounded, so it is
the double nearest to the decimal, bit for bit what ``strtod`` (and ``numpy.fromstring``) gives
(Clinger's fast path: W. D. Clinger, "How to read floating point numbers accurately", PLDI 1990).
The few numbers outside it (more than 15 significant digits, such as the 17 of a lowered line's
``repr``, or more than 22 decimals) are collected and read by ``numpy.fromstring`` in one call.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BLOCK_DELETE", "COLD_MIN_BYTES", "FRAMING_PERCENT", "LANGUAGE_IN_DROPPED", "MIN_BYTES",
           "clean_text", "read_words"]

#: Programs (and chunks) shorter than this take the parser's own passes (the compiled loops'
#: call overhead and the arrays sized for the worst case do not pay on a short one).
MIN_BYTES = 1 << 18
#: Before the compiled loops are loaded in this process, only a program at least this long
#: (bytes) loads them: it pays back the one-off cost of importing numba and loading them.
COLD_MIN_BYTES = 24 << 20

_OK, _OTHER = 0, 1
#: bits of the flags :func:`clean_text` returns: a '%' framing line, a '/' block-deleted line,
#: a '#', '[' or O in the text of such a line (which the NGC language layer may read)
FRAMING_PERCENT, BLOCK_DELETE, LANGUAGE_IN_DROPPED = 1, 2, 4
_MAX_MANTISSA = 1 << 53
_POW10 = np.array([10.0 ** k for k in range(23)])  # each one exact in binary64


def _clean(src, out):
    """Copy ``src`` (uint8: UTF-8 program) to ``out`` cleaned; return (length, newlines,
    flags, status).

    Cleaned as the parser's ``_cleaned`` does: blanks (space, tab, form feed, vertical tab)
    dropped, letters upper-cased, the text of lines starting with '%' or '/' dropped (their
    newline kept), ``( )`` and ``;`` comments removed. ``status`` is ``_OTHER`` at a comment
    not closed on its line, a '(' inside a comment, an O word or a '[': the parser's passes
    handle those.
    """
    n = src.shape[0]
    i = 0
    j = 0
    flags = 0
    newlines = 0
    line_start = True
    while i < n:
        b = src[i]
        if b == 32 or b == 9 or b == 12 or b == 11:  # blanks
            i += 1
            continue
        if b == 10:
            out[j] = 10
            j += 1
            newlines += 1
            line_start = True
            i += 1
            continue
        if line_start:
            line_start = False
            if b == 37 or b == 47:  # '%' framing, '/' block delete: the line's text goes
                flags |= FRAMING_PERCENT if b == 37 else BLOCK_DELETE
                while i < n and src[i] != 10:
                    c = src[i]
                    if c == 35 or c == 91 or c == 79 or c == 111:  # '#', '[', 'O', 'o'
                        flags |= LANGUAGE_IN_DROPPED
                    i += 1
                continue
        if b == 40:  # '(' comment: to its ')' on the same line, no '(' inside
            i += 1
            while i < n and src[i] != 41:
                if src[i] == 40 or src[i] == 10:
                    return j, newlines, flags, _OTHER
                i += 1
            if i == n:
                return j, newlines, flags, _OTHER
            i += 1
            continue
        if b == 59:  # ';' comment: to the end of the line
            while i < n and src[i] != 10:
                i += 1
            continue
        if 97 <= b <= 122:
            b -= 32
        if b == 79 or b == 91:  # 'O' word, '[' expression
            return j, newlines, flags, _OTHER
        out[j] = b
        j += 1
        i += 1
    return j, newlines, flags, _OK


def _scan(data, pow10, letters, values, lines, hard, hard_text):
    """Fill the word arrays from ``data`` (uint8: cleaned bytes).

    Returns ``(words, lines, hard numbers, their text's length, status)``. A number outside the
    exact fast path gets its word's index in ``hard`` and its text, blank-separated, in
    ``hard_text``, for ``strtod`` to read. ``status`` is ``_OTHER`` where a line is not
    ``(letter [+-] number)*``; the arrays are then incomplete and the caller reads the chunk
    otherwise.
    """
    n = data.shape[0]
    i = 0
    w = 0
    line = 0
    n_hard = 0
    t = 0
    while i < n:
        b = data[i]
        if b == 10:  # newline
            line += 1
            i += 1
            continue
        if b < 65 or b > 90:  # not a letter A-Z where a word must start
            return w, line + 1, n_hard, t, _OTHER
        letters[w] = b
        i += 1
        start = i
        negative = False
        if i < n and (data[i] == 43 or data[i] == 45):  # + -
            negative = data[i] == 45
            i += 1
        mantissa = 0
        digits = 0
        decimals = 0
        dot = False
        exact = True
        while i < n:
            c = data[i]
            if 48 <= c <= 57:
                if exact:
                    mantissa = mantissa * 10 + (c - 48)
                    exact = mantissa <= _MAX_MANTISSA
                digits += 1
                if dot:
                    decimals += 1
            elif c == 46:  # '.'
                if dot:
                    return w, line + 1, n_hard, t, _OTHER
                dot = True
            else:
                break
            i += 1
        if digits == 0:
            return w, line + 1, n_hard, t, _OTHER
        if exact and decimals <= 22:
            v = mantissa / pow10[decimals]
            values[w] = -v if negative else v
        else:
            hard[n_hard] = w
            n_hard += 1
            for k in range(start, i):
                hard_text[t] = data[k]
                t += 1
            hard_text[t] = 32
            t += 1
        lines[w] = line
        w += 1
    return w, line + 1, n_hard, t, _OK


def _spread(lidx, single, wline, values, n_letters, n_lines):
    """Per-line presence and value of each single letter; return (row, present, value, line).

    ``row[i]`` is the row of letter ``i`` in ``present`` / ``value`` (-1: not in the chunk);
    ``line`` is the first line where a letter repeats (-1: none). A repeated letter's last
    value is kept, as numpy's fancy assignment keeps it.
    """
    row = np.full(n_letters, -1, dtype=np.int64)
    for w in range(lidx.shape[0]):
        if single[w]:
            row[lidx[w]] = 0
    k = 0
    for i in range(n_letters):
        if row[i] == 0:
            row[i] = k
            k += 1
    present = np.zeros((k, n_lines), dtype=np.bool_)
    value = np.full((k, n_lines), np.nan)
    repeat = -1
    for w in range(lidx.shape[0]):
        if single[w]:
            r = row[lidx[w]]
            ln = wline[w]
            if present[r, ln] and repeat < 0:
                repeat = ln
            present[r, ln] = True
            value[r, ln] = values[w]
    return row, present, value, repeat


def spread(lidx, single, wline, values, n_letters: int, n_lines: int):
    """:func:`_spread` compiled: for :meth:`trajgen.gcode.parser._Parser.interpret`, on the
    words :func:`read_words` read (so only once the compiled loops are loaded)."""
    return _compiled()[2](lidx, single, wline, values, n_letters, n_lines)


_COMPILED: list = []


def _passes(n_bytes: int, program_bytes: int):
    """The compiled loops for a piece of ``n_bytes`` of a program of ``program_bytes``, or None
    where the parser's passes are the faster choice (see :data:`COLD_MIN_BYTES`)."""
    if n_bytes < MIN_BYTES or (not _COMPILED and program_bytes < COLD_MIN_BYTES):
        return None
    return _compiled()


def _compiled():
    """(clean, scan, spread) compiled by numba (cached on disk), or None when numba is not installed."""
    if not _COMPILED:
        try:
            import numba
        except ImportError:
            _COMPILED.append(None)
        else:
            compile_ = numba.njit(cache=True, nogil=True)
            _COMPILED.append((compile_(_clean), compile_(_scan), compile_(_spread)))
    return _COMPILED[0]


def clean_text(raw: bytes):
    """``(cleaned bytes, newlines, flags)`` of a program's UTF-8 bytes, or None (see the module).

    Parameters
    ----------
    raw : bytes
        The program text (newlines only, no carriage returns), UTF-8 encoded.

    Returns
    -------
    tuple or None
        The bytes :meth:`trajgen.gcode.parser._Parser._cleaned` gives (one line per source
        line), their number of newlines and the bits ``FRAMING_PERCENT``, ``BLOCK_DELETE`` and
        ``LANGUAGE_IN_DROPPED`` of the lines whose text it dropped; None
        when the program is short, numba is not installed, or the program has a construct that
        only the parser's passes clean.
    """
    if (passes := _passes(len(raw), len(raw))) is None:
        return None
    out = np.empty(len(raw), dtype=np.uint8)
    n, newlines, flags, status = passes[0](np.frombuffer(raw, dtype=np.uint8), out)
    if status != _OK:
        return None
    return out[:n].tobytes(), int(newlines), int(flags)


def read_words(data: bytes, program_bytes: int = 0):
    """``(letters, values, line of each word, number of lines)`` of a cleaned chunk, or None.

    Parameters
    ----------
    data : bytes
        Upper-case program lines without blanks or comments, joined by newlines.
    program_bytes : int, optional
        The length of the whole program (the choice of :data:`COLD_MIN_BYTES` is made on it).

    Returns
    -------
    tuple or None
        ``letters`` (uint8 codes), ``values`` (float64, program units), ``line`` (int64,
        0-based line of each word in ``data``) and the number of lines: the arrays of
        :meth:`trajgen.gcode.parser._Parser.words`, bit for bit; None when the chunk is short,
        numba is not installed, or a line is not ``(letter [+-] number)*`` (the parser's
        passes explain it).
    """
    if (passes := _passes(len(data), max(program_bytes, len(data)))) is None:
        return None
    size = len(data) // 2 + 1  # a word takes at least two bytes
    letters = np.empty(size, dtype=np.uint8)
    values = np.empty(size, dtype=np.float64)
    lines = np.empty(size, dtype=np.int64)
    hard = np.empty(size, dtype=np.int64)
    hard_text = np.empty(len(data) + 1, dtype=np.uint8)  # pages touched only where written
    w, n_lines, n_hard, t, status = passes[1](np.frombuffer(data, dtype=np.uint8), _POW10,
                                              letters, values, lines, hard, hard_text)
    if status != _OK:
        return None
    if n_hard:  # the numbers outside the fast path, read as the parser's passes read them
        values[hard[:n_hard]] = np.fromstring(hard_text[:t].tobytes(), sep=" ")  # noqa: NPY201
    return letters[:w], values[:w], lines[:w], n_lines
