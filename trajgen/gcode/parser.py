"""G-code front end: RS274NGC programs (LinuxCNC's dialect) into a :class:`Program` of arrays.

The whole file is read with vectorised passes: regular expressions remove comments and
whitespace and check that every line is a sequence of words, numpy extracts the words and carries
the modal state (motion, plane, units, distance modes, feed) from line to line by forward fills
and cumulative sums. No Python loop runs per word or per line; the only per-line code is the exact
lexer of :mod:`trajgen.gcode.lexer`, run on a line that has an error (to explain it with a column)
or on the rare line with a bracket expression. On a long program the byte-level passes (cleaning,
the line-shape check and the word reading) run as compiled loops instead
(:mod:`trajgen.gcode.fastscan`, numba), with the same bytes and arrays bit for bit; the moves
of the chunks are written in place into the program's arrays (:class:`_Moves`).

A program that uses a construct whose state only a line-by-line reading carries (work offsets,
G10, G92, G52, G53, G28 / G30, tool length offsets with a tool table, canned cycles, polar
coordinates, splines) is first lowered by :mod:`trajgen.gcode.canon` to plain absolute moves,
which these passes then read; a program with NGC control flow or parameters is first expanded by
``trajgen.ngc`` when that module is present (:func:`_language_expansion` is the one hook).
Either way ``Program.line`` keeps the source line of every move and errors name the source line.

Internal units: mm, rad, s. G20 scales the linear words (X Y Z I J K R), F and the G64 tolerance
by 25.4, never A, B or C, which are always degrees.

Conventions chosen where RS274 dialects differ (each is stated in the Program's notes when met):

- the start position of an axis is its first absolute coordinate in the program (0 when the axis
  is first moved incrementally or never), so the first rapid does not travel from a made-up origin;
- coordinates are the tool tip in the work coordinate system in effect when the program starts;
  offsets changed by the program (G92, G10, G54-G59.3, G52) are applied so that the path stays
  continuous (see :mod:`trajgen.gcode.canon`);
- G61 and G61.1 both request an exact stop at the end of every move (Fanuc's G61); G9 at the end
  of the moves of its line only (an extension: LinuxCNC 2.9 has no G9);
- M2 and M30 end the program; lines after the end are ignored. M0 (program stop), M1 (optional
  stop) and M60 (pallet change stop) are pauses, as in LinuxCNC: the program goes on after them
  (cycle start); the move before each is an exact stop and the pause is recorded in
  ``Program.pause``. User M codes M100-M199 are ignored with a note;
- G40, G49, G80, G43 (tool lengths 0 without a tool table), G54, G17-G19, G96/G97 and G98/G99
  are accepted; a G code still unsupported (G33, G76, G7 / G8, ...) is refused with its name;
- G38.2-G38.5 probes run as LinuxCNC's standalone interpreter runs them offline: a feed to the
  target, taken to trip there, then 0.254 mm (0.01 in) back toward the start (noted);
- a feed set in one unit mode keeps its physical value when the units change; switching from G93
  to G94 clears the feed, so the next feed move needs an F.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path as FsPath

import numpy as np

from ..errors import GCodeError, InputFileError
from .arcs import ArcBlock, arc_centres
from .canon import CANON_G, CANON_G_SETUP, CANON_M_SETUP, POLAR_WORDS, lower, lower_stream
from .codes import (
    _G, G, Group, _G_GROUP, _G_OK, _IGNORED_LETTERS, _KNOWN_LETTER, _LETTER_INDEX, _LETTER_LUT,
    _M_GROUP_LUT, _UNKNOWN_LETTERS, _USED, SEQUENTIAL,
)
from .collect import ErrorCollector, Priority
from .fastscan import (
    BLOCK_DELETE, FRAMING_PERCENT, LANGUAGE_IN_DROPPED, clean_text, read_words, spread,
)
from .lexer import column_of, format_number, lex_line
from .modal import _chunks, _ffill, _last_index, _ModalState
from .program import (
    AXES, CCW, CW, DWELL, FEED_PER_MINUTE, INVERSE_TIME, LINE, PAUSE_CODES, RAPID, ROTARY,
    Program,
)
from .scan import (
    _END_RE, _FRAMING, _NONBLANK_RE, _NUMBERS_ONLY, _PROGRAM_NUMBER_RE, _SKELETON, _UPPER,
    _byte_classes, _drop_lines_starting, _first_bad_line, _strip_comments,
)
from .setup import MachineSetup, read_tool_table, read_var_file

__all__ = ["parse"]





def read_source(source, name):
    """(text, display name, sha256) of a path, bytes or program text."""
    if isinstance(source, (bytes, bytearray)):
        data = bytes(source)
        return _decode(data), name or "<program>", hashlib.sha256(data).hexdigest()
    is_path = isinstance(source, os.PathLike)
    if isinstance(source, str) and "\n" not in source and len(source) < 4096:
        if os.path.isfile(source) or re.search(r"\.(nc|ngc|gcode|tap|cnc|txt|iso|mpf|h)$",
                                               source, re.I):
            is_path = True
    if is_path:
        path = FsPath(source)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise InputFileError(str(path), f"cannot read: {exc.strerror or exc}") from None
        return _decode(data), name or str(path), hashlib.sha256(data).hexdigest()
    text = str(source)
    return text, name or "<program>", hashlib.sha256(text.encode("utf-8", "replace")).hexdigest()


def _decode(data: bytes) -> str:
    # Bytes that are not UTF-8 become U+FFFD: harmless inside comments, a located
    # "bad character" error anywhere else.
    return data.decode("utf-8-sig", errors="replace")


def parse(source, *, name: str | None = None, var_file=None, tool_table=None,
          setup: MachineSetup | None = None, interpreter: str = "trajgen") -> Program:
    """Parse a G-code program into a :class:`Program`.

    Parameters
    ----------
    source : str, os.PathLike or bytes
        A file path, or the program text itself.
    name : str, optional
        Name used in error messages and metadata (defaults to the path, or ``<program>``).
    var_file : str or os.PathLike, optional
        LinuxCNC parameter file (``.var``): work offsets G54-G59.3, the active system (#5220),
        G28 / G30 home positions (#5161-, #5181-) and G92 offsets, in mm.
    tool_table : str or os.PathLike, optional
        LinuxCNC tool table (``.tbl``): tool length offsets (mm) for G43.
    setup : MachineSetup, optional
        The same as data (for example built from the machine file); ``var_file`` and
        ``tool_table`` override its entries.
    interpreter : {"trajgen", "linuxcnc"}
        ``"linuxcnc"`` reads the program through LinuxCNC's ``rs274`` (when installed: the whole
        LinuxCNC language, O-words and remaps included; see :mod:`trajgen.gcode.linuxcnc`).

    Returns
    -------
    Program
        ``len(program)`` is the number of moves.

    Raises
    ------
    GCodeError
        ``file:line:col: message`` for anything the program gets wrong or uses that trajgen does
        not support. The first error in file order is reported.
    InputFileError
        ``var_file`` or ``tool_table`` unreadable or malformed.

    Examples
    --------
    >>> prog = parse("G21 G90 G1 X10 Y5 F600\\nG2 X20 Y5 I5 J0\\nM2")
    >>> len(prog), prog.feed[0]
    (2, 10.0)
    """
    text, display, digest = read_source(source, name)
    if interpreter == "linuxcnc":
        from .linuxcnc import parse_linuxcnc

        path = source if isinstance(source, os.PathLike) or (
            isinstance(source, str) and os.path.isfile(source)) else None
        return parse_linuxcnc(path, text=text, display=display, digest=digest,
                              var_file=var_file, tool_table=tool_table)
    if interpreter != "trajgen":
        raise ValueError(f"interpreter must be 'trajgen' or 'linuxcnc', not {interpreter!r}")
    given = setup is not None or var_file is not None or tool_table is not None
    setup = _setup(setup, var_file, tool_table)
    try:
        program = _parse_text(text, display, setup, given)
    except GCodeError as err:
        raise err.with_file(display) from None
    return Program(**{**program, "source": display, "sha256": digest})


def _setup(setup, var_file, tool_table) -> MachineSetup:
    out = MachineSetup() if setup is None else MachineSetup(
        dict(setup.params), dict(setup.tools), list(setup.sources))
    if var_file is not None:
        out.params.update(read_var_file(var_file))
        out.sources.append(str(var_file))
    if tool_table is not None:
        out.tools.update(read_tool_table(tool_table))
        out.sources.append(str(tool_table))
    return out


# a numbered machine parameter read by a program (#5000-#5499: probe results, homes, offsets,
# tool data, the current position): the program's lines are then lowered as they are expanded
_MACHINE_PARAMETER = re.compile(r"#\s*5[0-4]\d\d(?!\d)")


def _language_expansion(text: str, display: str, setup: MachineSetup, notes: dict):
    """Hook for the NGC language layer (parameters, expressions, O-word control flow).

    Returns ``(lines, source line of each, lowered)`` when ``trajgen.ngc`` is present and the
    program needs it, else None (the program is read as it is). ``lowered`` is what
    :func:`~trajgen.gcode.canon.lower` returns for the lines when they were lowered as the NGC
    layer yielded them (up to each read), so that it could read the machine parameters they
    leave (a program that names one), else None.
    """
    try:
        from .. import ngc
    except ImportError:
        return None
    if not ngc.needs_interpreter(text):
        return None
    if _MACHINE_PARAMETER.search(text) is None:
        pairs = list(ngc.expand(text, display))
        return [t for _, t in pairs], [int(n) for n, _ in pairs], None
    canon = lower_stream(setup, notes)
    lines: list[str] = []
    where: list[int] = []
    try:
        for n, line in ngc.expand(text, display, machine=canon):
            lines.append(line)
            where.append(int(n))
            canon.add(line)
        lowered = canon.finish()
    except GCodeError as err:
        if err.file is not None:  # the NGC layer's, at its source line
            raise
        raise _remap(err, where, None, text.split("\n")) from None
    return lines, where, lowered


def _parse_text(text: str, display: str, setup: MachineSetup, setup_given: bool) -> dict:
    """The program dict of ``text``: vectorised passes, after the sequential ones it needs."""
    parser = _Parser(text, detect=_DETECT_SETUP if setup_given else _DETECT)
    notes: dict[str, None] = {}
    expanded = None if parser.plain() else _language_expansion(parser.text, display, setup,
                                                                notes)
    lowered = None
    if expanded is None:
        try:
            return parser.parse()
        except _NeedsCanon:
            lines, source_line = parser.text.split("\n"), None
    else:
        lines, source_line, lowered = expanded
        source_raw = parser.text.split("\n")
        flat = _Parser("\n".join(lines), detect=parser.detect)
        try:  # expanded lines without sequential constructs: straight to the vectorised passes
            if lowered is not None:
                raise _NeedsCanon
            program = flat.parse()
        except _NeedsCanon:
            pass
        except GCodeError as err:
            raise _remap(err, np.asarray(source_line), lines, source_raw) from None
        else:
            program["line"] = np.asarray(source_line, dtype=np.int32)[program["line"] - 1]
            program["lines"] = len(source_raw)
            return program
    source_raw = parser.text.split("\n")
    if lowered is None:
        try:
            lowered = lower(lines, setup, notes)
        except GCodeError as err:
            raise _remap(err, source_line, None, source_raw) from None
    lowered, lmap, shifts = lowered
    lmap = np.asarray(lmap, dtype=np.int64)
    if source_line is not None:
        lmap = np.asarray(source_line, dtype=np.int64)[lmap - 1]
    low = _Parser(lowered, shifts=shifts)
    try:
        program = low.parse()
    except GCodeError as err:
        raise _remap(err, lmap, low.raw_lines, source_raw) from None
    program["line"] = lmap[program["line"] - 1].astype(np.int32)
    program["notes"] = tuple(sorted(set(program["notes"]) | set(notes)))
    program["lines"] = len(source_raw)
    return program


class _NeedsCanon(Exception):
    """The vectorised passes met a construct of :mod:`trajgen.gcode.canon`."""


def _lookup(codes, size):
    table = np.zeros(size, dtype=bool)
    table[list(codes)] = True
    return table


_DETECT = (_lookup(CANON_G, 1000), _lookup((), 100))
_DETECT_SETUP = (_lookup(CANON_G + CANON_G_SETUP, 1000), _lookup(CANON_M_SETUP, 100))


def _remap(err: GCodeError, line_map, lowered, source_raw) -> GCodeError:
    """``err`` of a lowered or expanded line, at its source line (and word, when found there)."""
    if line_map is None:
        return err
    line = int(line_map[err.line - 1]) if 0 < err.line <= len(line_map) else err.line
    col = err.col
    if lowered is not None and 0 < err.line <= len(lowered):
        raw = lowered[err.line - 1]
        letter = raw[err.col - 1].upper() if 0 < err.col <= len(raw) else ""
        src = source_raw[line - 1] if 0 < line <= len(source_raw) else ""
        col = column_of(src, line, letter) if letter.isalpha() else 1
    return GCodeError(line, col, err.msg)


class _Moves:
    """The move arrays of a program, filled chunk by chunk in place (no copy at the end).

    Room is reserved for the moves the first chunk's density predicts (at most one a line) and
    grows by reallocation when a later chunk needs more.
    """

    def __init__(self, data: bytes, max_moves: int):
        self.bytes, self.max = len(data), max_moves
        self.out: dict[str, np.ndarray] = {}
        self.size = 0

    def done(self) -> list[dict]:
        """The moves so far as one part (views that :meth:`_Parser.interpret` may amend)."""
        if not self.size:
            return []
        return [{k: v[:self.size] for k, v in self.out.items()}]

    def add(self, part: dict, chunk_bytes: int) -> None:
        n = len(part["kind"])
        if not self.out:
            guess = int(1.25 * n * self.bytes / max(chunk_bytes, 1)) + 1024
            room = min(self.max, max(guess, n))
            self.out = {k: np.empty((room,) + v.shape[1:], v.dtype) for k, v in part.items()}
        room = len(self.out["kind"])
        if self.size + n > room:  # rare: a copy
            room = min(self.max, max(2 * room, self.size + n))
            for k, v in self.out.items():
                self.out[k] = np.empty((room,) + v.shape[1:], v.dtype)
                self.out[k][:self.size] = v[:self.size]
        for k, v in part.items():
            self.out[k][self.size:self.size + n] = v
        self.size += n

    def arrays(self) -> dict:
        """The arrays, cut to the moves: views of the room reserved (no copy; the room
        beyond the moves, at most a quarter more, is kept with them)."""
        return {k: v[:self.size] for k, v in self.out.items()}


class _Parser:
    """Whole-file passes; see the module docstring."""

    def __init__(self, text: str, detect=None, shifts=None):
        self.detect = detect  # (G x10, M) lookup tables of the codes that need canon, or None
        self.shifts = shifts  # canon.Shifts of lowered text: axis words still to move, or None
        if text.startswith("\ufeff"):
            text = text[1:]
        if "\r" in text:
            text = text.replace("\r\n", "\n").replace("\r", "\n")
        self.text = text
        self._raw_lines: list[str] | None = None
        self._clean: bytes | None = None
        self._newlines: int | None = None  # of the program (the cleaned bytes keep each one)
        self._raw: bytes | None = None  # the text as UTF-8, until it is cleaned
        self._plain = False
        self.notes: dict[str, None] = {}
        self.offset = 0  # first line (0-based) of the chunk being interpreted

    @property
    def raw_lines(self) -> list[str]:
        """The source lines, split only when an error or an expression needs them."""
        if self._raw_lines is None:
            self._raw_lines = self.text.split("\n")
        return self._raw_lines

    # ------------------------------------------------------------------ lexical stage
    def clean(self) -> bytes:
        """The program as bytes: upper case, no comments, no blanks; one line per source line."""
        if self._clean is None:
            self.plain()  # the compiled cleaning keeps its bytes even where it finds language
        if self._clean is None:
            self._clean = self._cleaned()
            self._newlines = self._clean.count(b"\n")
        return self._clean

    def plain(self) -> bool:
        """Whether the compiled cleaning (:func:`~trajgen.gcode.fastscan.clean_text`) read the
        program and found no NGC language in it: no O word and no '[' outside comments (that
        pass leaves those to :meth:`_cleaned`), none in the lines it dropped, and no '#'; so
        ``ngc.needs_interpreter`` would say False. The cleaned bytes are kept."""
        if self._clean is None and self._raw is None:
            self._raw = self.text.encode("utf-8", errors="replace")
            fast = clean_text(self._raw)
            if fast is not None:
                data, newlines, flags = fast
                for bit, (_, note) in zip((FRAMING_PERCENT, BLOCK_DELETE), _FRAMING):
                    if flags & bit:
                        self.notes[note] = None
                self._clean, self._newlines, self._raw = data, newlines, None
                self._plain = not flags & LANGUAGE_IN_DROPPED and b"#" not in data
        return self._clean is not None and self._plain

    def _cleaned(self) -> bytes:
        raw, self._raw = self._raw, None
        # one pass to upper case and drop blanks (comments are removed whole after it)
        data = b"\n" + raw.translate(_UPPER, b" \t\f\v")
        for marker, note in _FRAMING:
            if marker in data:
                data = _drop_lines_starting(data, marker)
                self.notes[note] = None
        data = _strip_comments(data[1:])
        if b"O" in data:
            data, n = _PROGRAM_NUMBER_RE.subn(b"", data)
            if n:
                self.notes["program number (O word) ignored"] = None
        if b"[" in data:
            data = self._evaluate_expressions(data)
        return data

    def _evaluate_expressions(self, data: bytes) -> bytes:
        lines = data.split(b"\n")
        for i, ln in enumerate(lines):
            if b"[" in ln:
                try:
                    words = lex_line(self.raw_lines[i], i + 1)
                except GCodeError:
                    continue  # left as is: the word check reports it
                lines[i] = "".join(f"{w}{format_number(v)}" for w, v, _ in words).encode()
                self.notes["constant bracket expressions evaluated"] = None
        return b"\n".join(lines)

    def parse(self) -> dict:
        data = self.clean()
        end = _END_RE.search(data)
        if end is not None:
            cut = data.find(b"\n", end.end())
            if cut >= 0:
                if _NONBLANK_RE.search(data, cut):
                    end_line = data.count(b"\n", 0, end.start())
                    self.notes[f"lines after the program end on line {end_line + 1} ignored"] = None
                data = data[:cut]
        else:
            self.notes["no program end (M2 or M30): the program ends at the last line"] = None
        state = _ModalState()
        moves = _Moves(data, self._newlines + 1)
        offset = 0
        for chunk in _chunks(data, _CHUNK_BYTES):
            self.offset = offset
            words = read_words(chunk, len(data))  # compiled; None: the numpy passes below
            compiled = words is not None
            if words is None:
                local = _first_bad_line(chunk, _byte_classes(chunk))
                if local is not None:
                    line0 = offset + local
                    raise self._earliest(line0, lambda: self._lexical_error(line0))
                words = self.words(chunk)
            moves.add(self.interpret(words, state, moves.done(), compiled), len(chunk))
            offset += words[3]
        self.offset = 0
        if not state.units_given and state.xyz_given:
            self.notes["no G20/G21: millimetres assumed"] = None
        if np.any(state.first_position != 0):
            self.notes["start position taken from the first coordinates of each axis"] = None
        program = moves.arrays()
        program.update(notes=tuple(sorted(self.notes)), lines=self._newlines + 1)
        return program

    def _lexical_error(self, line0: int) -> GCodeError:
        try:
            words = lex_line(self.raw_lines[line0], line0 + 1)
        except GCodeError as err:
            return err
        if self.detect is not None and any(w in POLAR_WORDS for w, _, _ in words):
            raise _NeedsCanon
        return GCodeError(line0 + 1, 1, "cannot read this line")

    def _earliest(self, line0: int, make_error) -> GCodeError:
        """The error at ``line0``, unless the lines before it hold an earlier one."""
        prefix = _Parser("\n".join(self.raw_lines[:line0]), detect=self.detect,
                         shifts=self.shifts)
        try:
            prefix.parse()
        except GCodeError as err:
            return err
        return make_error()

    # ------------------------------------------------------------------ words
    def words(self, data: bytes):
        """Letters, values and 0-based line of every word, in file order.

        Byte deletion and translation (``bytes.translate``) do the heavy lifting: the letters are
        the bytes left when the numbers and newlines are deleted; the line of each word comes from
        the letters-and-newlines skeleton; the values from one ``fromstring`` over the numbers.
        """
        letters = np.frombuffer(data.translate(None, b"0123456789.+-\n"), dtype=np.uint8)
        skeleton = np.frombuffer(data.translate(_SKELETON, b"0123456789.+-"), dtype=np.uint8)
        is_newline = skeleton == 0
        line = np.cumsum(is_newline)[~is_newline]
        values = np.fromstring(data.translate(_NUMBERS_ONLY), sep=" ")  # noqa: NPY201 (text mode)
        return letters, values, line, data.count(b"\n") + 1

    def error_at(self, line0: int, letter: str | None, msg: str, nth: int = 0) -> GCodeError:
        """The error at line ``line0`` of the current chunk, located at its ``nth`` ``letter``."""
        line0 += self.offset
        raw = self.raw_lines[line0] if line0 < len(self.raw_lines) else ""
        return GCodeError(line0 + 1, column_of(raw, line0 + 1, letter, nth), msg)

    def raise_first(self, errors: ErrorCollector):
        """Raise the earliest error collected, checking the prefix of the program first."""
        first = errors.first()
        if first is not None:
            line0, _, make = first
            raise self._earliest(line0 + self.offset, make)

    # ------------------------------------------------------------------ interpretation
    def interpret(self, words: tuple, state: "_ModalState", done: list[dict],
                  compiled: bool = False) -> dict:
        """Moves of one chunk of lines (its :meth:`words`), continuing the modal ``state`` of
        the chunks ``done``; ``compiled``: the words came from the compiled loops, which then
        spread them over the lines too."""
        letters, values, wline, n_lines = words
        errors = ErrorCollector()

        def char(k: int) -> str:
            return chr(int(letters[k]))

        # unknown letters
        known = _KNOWN_LETTER[letters]
        if not np.all(known):
            k = int(np.argmin(known))
            ch = char(k)
            msg = _UNKNOWN_LETTERS.get(ch) or f"unknown word letter {ch}"
            errors.append((int(wline[k]), Priority.LETTER, lambda k=k, ch=ch, msg=msg:
                           self.error_at(int(wline[k]), ch, msg)))
        finite = np.isfinite(values)
        if not np.all(finite):
            k = int(np.argmin(finite))
            errors.append((int(wline[k]), Priority.VALUE, lambda k=k: self.error_at(
                int(wline[k]), char(k), f"{char(k)} word: value is not finite")))

        lidx = _LETTER_LUT[letters]
        is_g = letters == ord("G")
        is_m = letters == ord("M")
        single = ~(is_g | is_m) & known

        # repeated words (G and M may repeat; their modal groups are checked below) and the
        # per-line values of the single letters (only the letters the program uses)
        if compiled:
            P, V, first = self._spread_compiled(lidx, single, wline, values, n_lines)
        else:
            P, V, first = self._spread(lidx, single, wline, values, n_lines)
        absent_p = P["G"]  # G and M are never single letters: they hold the shared absent arrays
        if self.shifts is not None:
            self.shifts.apply(self.offset, n_lines, {a: P[a] for a in AXES if P[a] is not absent_p},
                              V)
        if first >= 0:
            seg = lidx[single & (wline == first)]
            counts = np.bincount(seg, minlength=len(_USED))
            ch = _USED[int(np.argmax(counts > 1))]
            errors.append((first, Priority.REPEATED_WORD,
                           lambda first=first, ch=ch: self.error_at(
                first, ch, f"repeated word: {ch} appears twice on the line", nth=1)))

        # G codes
        gv = values[is_g]
        gl = wline[is_g]
        g10 = np.rint(gv * 10).astype(np.int64)
        bad_g = (gv < 0) | (np.abs(gv * 10 - g10) > 1e-6) | (g10 >= 1000) | (g10 < 0)
        g10c = np.clip(g10, 0, 999)
        group = np.where(bad_g, -1, _G_GROUP[g10c])
        okc = np.where(bad_g, 0, _G_OK[g10c])
        if self.detect is not None:
            m_codes = values[is_m]
            m_c = np.clip(np.rint(m_codes), 0, 99).astype(np.int64)
            if np.any(self.detect[0][g10c] & ~bad_g) or np.any(self.detect[1][m_c] &
                                                               (m_codes < 100)):
                raise _NeedsCanon
        unknown = group < 0
        if np.any(unknown):
            k = int(np.flatnonzero(unknown)[0])
            ln = int(gl[k])
            txt = format_number(float(gv[k]))
            msg = f"negative G code G{txt}" if gv[k] < 0 else f"unknown G code G{txt}"
            nth = int(np.count_nonzero(gl[:k] == ln))
            errors.append((ln, Priority.CODE,
                           lambda ln=ln, msg=msg, nth=nth: self.error_at(ln, "G", msg, nth)))
        refused = (okc == 0) & ~unknown
        if np.any(refused):
            k = int(np.flatnonzero(refused)[0])
            ln = int(gl[k])
            msg = _G[int(g10[k])][1]
            nth = int(np.count_nonzero(gl[:k] == ln))
            errors.append((ln, Priority.PASSED_ON if int(g10[k]) in SEQUENTIAL else Priority.CODE,
                           lambda ln=ln, msg=msg, nth=nth: self.error_at(ln, "G", msg, nth)))
        # G80 beside another motion code on its line (a common CAM habit) is redundant: drop it
        motion_g = (group == Group.MOTION) & ~bad_g
        with_other = np.isin(gl, gl[motion_g & (g10 != G.CYCLE_OFF)])
        group = np.where(motion_g & (g10 == G.CYCLE_OFF) & with_other, -2, group)
        modal = (group > 0)
        gkey = gl[modal] * 16 + group[modal]
        order = np.argsort(gkey, kind="stable")
        gks = gkey[order]
        gdup = np.flatnonzero(gks[1:] == gks[:-1])
        if len(gdup):
            j = gdup[np.argmin(gks[gdup] // 16)]
            ln = int(gks[j] // 16)
            codes = g10[modal][order][j:j + 2]
            names = " and ".join("G" + format_number(c / 10) for c in codes)
            errors.append((ln, Priority.MODAL_GROUP, lambda ln=ln, names=names: self.error_at(
                ln, "G", f"two G codes of one modal group on a line: {names}", 1)))
        # group 0 (non-modal): only G4 is supported; two of them is a repeat
        g4_lines = gl[(g10 == G.DWELL) & ~bad_g]
        if len(g4_lines) != len(np.unique(g4_lines)):
            u, c = np.unique(g4_lines, return_counts=True)
            ln = int(u[c > 1][0])
            errors.append((ln, Priority.MODAL_GROUP,
                           lambda ln=ln: self.error_at(ln, "G", "G4 twice on a line", 1)))
        for c in np.unique(g10[okc == 2]):
            self.notes[f"ignored: {_G[int(c)][2]}"] = None
        wcs_codes = g10[okc == 3]
        if wcs_codes.size:
            if state.wcs is None:
                state.wcs = int(wcs_codes[0])
                self.notes[f"{_G[state.wcs][2]}: program coordinates are taken as the workpiece "
                           "frame"] = None
            other = np.flatnonzero((okc == 3) & (g10 != state.wcs))
            if other.size:
                ln = int(gl[other[0]])
                errors.append((ln, Priority.CODE, lambda ln=ln: self.error_at(
                    ln, "G", "switching work offsets (G54-G59) within a program is not supported")))

        # M codes
        mv = values[is_m]
        ml = wline[is_m]
        m_int = np.rint(mv).astype(np.int64)
        bad_m = (mv < 0) | (np.abs(mv - m_int) > 1e-9)
        if np.any(bad_m):
            k = int(np.flatnonzero(bad_m)[0])
            ln = int(ml[k])
            errors.append((ln, Priority.CODE, lambda ln=ln, v=mv[k]: self.error_at(
                ln, "M", f"bad M code M{format_number(float(v))}")))
        if len(mv):
            mg = _M_GROUP_LUT[np.clip(m_int, 0, len(_M_GROUP_LUT) - 1)]
            mg = np.where(m_int >= len(_M_GROUP_LUT), -1, mg)
            sel = mg >= 0
            mks = np.sort(ml[sel] * 16 + mg[sel])
            mdup = np.flatnonzero(mks[1:] == mks[:-1])
            if len(mdup):
                ln = int(mks[mdup[0]] // 16)
                errors.append((ln, Priority.MODAL_GROUP, lambda ln=ln: self.error_at(
                    ln, "M", "two M codes of one modal group on a line", 1)))
            for c in np.unique(m_int):
                if 100 <= int(c) <= 199:
                    self.notes[f"ignored: M{int(c)} (user M code: a program of the machine's "
                               "controller)"] = None
                elif int(c) not in (2, 30) + PAUSE_CODES:
                    self.notes[f"ignored: M{int(c)}"] = None
        for c, txt in _IGNORED_LETTERS.items():
            if np.any(P[c]):
                self.notes[f"ignored: {txt}"] = None
        self.raise_first(errors)

        def line_code(grp: int) -> np.ndarray:
            """code*10 of group ``grp`` on each line, -1 where absent."""
            out = np.full(n_lines, -1, dtype=np.int64)
            sel = (group == grp) & ~bad_g
            out[gl[sel]] = g10[sel]
            return out

        def modal(grp: int, name: str) -> np.ndarray:
            """Code*10 of modal group ``grp`` in effect on each line, carried in ``state``."""
            code = line_code(grp)
            value = _ffill(code, code >= 0, getattr(state, name))
            if value.size:
                setattr(state, name, int(value[-1]))
            return value

        motion = modal(Group.MOTION, "motion")
        plane_c = modal(Group.PLANE, "plane")
        dist = modal(Group.DISTANCE, "dist")
        arcdist = modal(Group.ARC_DISTANCE, "arcdist")
        fmode_before = state.fmode
        fmode = modal(Group.FEED_MODE, "fmode")
        units_set = line_code(Group.UNITS)
        units = modal(Group.UNITS, "units")
        path_set = line_code(Group.PATH_CONTROL)
        has_g4 = np.zeros(n_lines, dtype=bool)
        has_g4[g4_lines] = True
        state.units_given |= bool(np.any(units_set >= 0))
        state.xyz_given |= bool(np.any(P["X"] | P["Y"] | P["Z"]))

        scale = np.where(units == G.INCH, 25.4, 1.0)
        inch = units == G.INCH
        plane = np.select([plane_c == G.PLANE_XZ, plane_c == G.PLANE_YZ], [1, 2], 0)
        incremental = dist == G.INCREMENTAL

        # ---- which lines move
        has_axis = P["X"] | P["Y"] | P["Z"] | P["A"] | P["B"] | P["C"]
        arc_mode = (motion == G.ARC_CW) | (motion == G.ARC_CCW)
        has_ijk = P["I"] | P["J"] | P["K"]
        arc_line = arc_mode & (has_axis | has_ijk | P["R"]) & ~has_g4
        move_line = (has_axis & (motion >= 0) & (motion != G.CYCLE_OFF) & ~has_g4) | arc_line
        bad = has_axis & ((motion < 0) | (motion == G.CYCLE_OFF)) & ~has_g4
        self._first(errors, bad, Priority.WORDS, None,
                    "axis words with no motion mode in effect (G0, G1, G2 or G3)")
        self._first(errors, has_g4 & has_axis, Priority.WORDS, "G",
                    "G4 dwell on a line with axis words: put the dwell on its own line")
        self._first(errors, has_g4 & ~P["P"], Priority.WORDS, "G",
                    "G4 dwell without its time P (seconds)")
        self._first(errors, has_g4 & P["P"] & (V["P"] < 0), Priority.WORDS, "P",
                    "negative dwell time P")
        for c in "IJK":
            self._first(errors, P[c] & ~arc_line, Priority.WORD_USE, c,
                        f"{c} word with no arc (G2/G3) to use it")
        self._first(errors, P["R"] & ~arc_line, Priority.WORD_USE, "R",
                    "R word with no arc (G2/G3) to use it")
        m_with_p = np.zeros(n_lines, dtype=bool)  # M62-M68 (digital/analog I/O) take P and Q
        m_with_p[ml[(m_int >= 62) & (m_int <= 68)]] = True
        p_user = has_g4 | arc_line | (path_set == G.BLEND) | m_with_p
        self._first(errors, P["P"] & ~p_user, Priority.WORD_USE, "P",
                    "P word with no G code that uses it (G4, G2/G3 or G64)")
        self._first(errors, P["Q"] & (path_set != G.BLEND) & ~m_with_p, Priority.WORD_USE, "Q",
                    "Q word without G64")
        self._first(errors, P["F"] & (V["F"] < 0), Priority.WORD_USE, "F", "negative feed rate F")
        self._first(errors, P["P"] & (path_set == G.BLEND) & (V["P"] < 0), Priority.WORD_USE, "P",
                    "negative G64 blending tolerance P")

        # ---- feed: carried forward, cleared when switching from G93 to G94
        previous = np.concatenate(([fmode_before], fmode[:-1]))
        switch_to_94 = (fmode == G.UNITS_PER_MINUTE) & (previous == G.INVERSE_TIME)
        f_event = P["F"] | switch_to_94
        f_lin = _ffill(np.where(P["F"], V["F"] * scale, 0.0), f_event, state.f_lin)  # mm/min
        f_raw = _ffill(np.where(P["F"], V["F"], 0.0), f_event, state.f_raw)  # deg/min (rotary)
        if n_lines:
            state.f_lin, state.f_raw = float(f_lin[-1]), float(f_raw[-1])
        feed_move = move_line & (motion != 0)
        g93 = fmode == G.INVERSE_TIME
        self._first(errors, feed_move & g93 & ~P["F"], Priority.FEED, None,
                    "G93 inverse-time move without F on its line")
        self._first(errors, feed_move & g93 & P["F"] & (V["F"] == 0), Priority.FEED, "F",
                    "G93 inverse-time move with F0")
        self._first(errors, feed_move & ~g93 & (f_raw <= 0), Priority.FEED, None,
                    "feed move with no feed rate set (F)")

        # ---- path control (exact stop, G64 P Q)
        pc = modal(Group.PATH_CONTROL, "path_control")
        exact = (pc == G.EXACT_STOP) | (pc == G.EXACT_PATH)
        g64p = (path_set == G.BLEND)
        tol = _ffill(np.where(g64p & P["P"], V["P"] * scale, np.nan), g64p, state.tol)
        tq = _ffill(np.where(g64p & P["Q"], V["Q"] * scale, np.nan), g64p, state.tq)
        if n_lines:
            state.tol, state.tq = float(tol[-1]), float(tq[-1])

        # ---- positions: absolute words reset, incremental words accumulate
        self.raise_first(errors)

        # ---- moves; positions change only on move lines, so each move starts where the
        # previous one ended: absolute words reset an axis, incremental words accumulate
        mlines = np.flatnonzero(move_line | has_g4)
        n = len(mlines)
        mot = motion[mlines]
        kind = np.select([has_g4[mlines], mot == G.RAPID, mot == G.LINE, mot == G.ARC_CW,
                          mot == G.ARC_CCW],
                         [DWELL, RAPID, LINE, CW, CCW], -1).astype(np.int8)
        end = np.empty((n, 6))
        start_pos = state.position
        inc_m = incremental[mlines]
        scale_m = scale[mlines]
        for a, name in enumerate(AXES):
            if P[name] is absent_p or n == 0:
                end[:, a] = start_pos[a]
                continue
            w = P[name][mlines]
            v = V[name][mlines] * (np.deg2rad(1.0) if ROTARY[a] else scale_m)
            absw = w & ~inc_m
            if not state.seen[a]:
                # an axis starts at its first absolute coordinate; moves already made in
                # earlier chunks held it there too
                first_w = int(np.argmax(w))
                if absw[first_w]:
                    start_pos[a] = state.first_position[a] = v[first_w]
                    for part in done:
                        part["start"][:, a] = part["end"][:, a] = v[first_w]
                state.seen[a] = True
            csum = np.cumsum(np.where(w & inc_m, v, 0.0))
            j = _last_index(absw)
            jj = np.maximum(j, 0)
            end[:, a] = np.where(j >= 0, v[jj] - csum[jj], start_pos[a]) + csum
        start = np.empty_like(end)
        if n:
            start[0] = start_pos
            start[1:] = end[:-1]
            state.position = end[-1].copy()
        moved = end != start
        rotary_only = ~(moved[:, 0] | moved[:, 1] | moved[:, 2]) & \
            (moved[:, 3] | moved[:, 4] | moved[:, 5]) & (kind != CW) & (kind != CCW)
        feed_mode = np.where(g93[mlines], INVERSE_TIME, FEED_PER_MINUTE).astype(np.int8)
        is_feed = (kind == LINE) | (kind == CW) | (kind == CCW)
        feed = np.where(rotary_only, np.deg2rad(f_raw[mlines]) / 60.0, f_lin[mlines] / 60.0)
        feed = np.where(is_feed & (feed_mode == FEED_PER_MINUTE), feed, np.nan)
        duration = np.full(n, np.nan)
        inv = is_feed & (feed_mode == INVERSE_TIME)
        duration[inv] = 60.0 / V["F"][mlines][inv]
        dw = kind == DWELL
        duration[dw] = V["P"][mlines][dw]
        g9 = np.zeros(n_lines, dtype=bool)
        g9[gl[(g10 == G.EXACT_STOP_BLOCK) & ~bad_g]] = True
        exact_stop = exact[mlines] | dw | g9[mlines]
        pause = self._pauses(ml, m_int, mlines, done)
        exact_stop |= pause >= 0
        arcs = np.flatnonzero((kind == CW) | (kind == CCW))
        center, turns = arc_centres(ArcBlock(arcs, mlines, start, end, kind, plane, arcdist,
                                             scale, inch, P, V), errors, self.error_at)
        self.raise_first(errors)
        return dict(
            kind=kind, start=start, end=end, feed=feed, duration=duration, feed_mode=feed_mode,
            center=center, turns=turns, plane=plane[mlines].astype(np.int8),
            line=(mlines + 1 + self.offset).astype(np.int32), exact_stop=exact_stop,
            blend_tol=tol[mlines], blend_q=tq[mlines], pause=pause,
        )

    @staticmethod
    def _absent(n_lines: int):
        absent_p = np.zeros(n_lines, dtype=bool)
        absent_v = np.full(n_lines, np.nan)
        absent_p.flags.writeable = False
        absent_v.flags.writeable = False
        return absent_p, absent_v

    def _spread(self, lidx, single, wline, values, n_lines):
        """``(P, V, first line with a repeated letter or -1)``: per letter of ``_USED``, whether
        each line has it and its value there (NaN where absent)."""
        # a line repeats a letter where the sum of the letters' bits differs from their OR
        sl = wline[single]
        bits = np.left_shift(np.int64(1), lidx[single].astype(np.int64))
        first = -1
        if sl.size:
            starts = np.flatnonzero(np.concatenate(([True], sl[1:] != sl[:-1])))
            repeat = np.add.reduceat(bits, starts) != np.bitwise_or.reduceat(bits, starts)
            if np.any(repeat):
                first = int(sl[starts[int(np.argmax(repeat))]])
        P: dict[str, np.ndarray] = {}
        V: dict[str, np.ndarray] = {}
        absent_p, absent_v = self._absent(n_lines)
        si = lidx[single]
        by_letter = np.argsort(si, kind="stable")
        bounds = np.concatenate(([0], np.cumsum(np.bincount(si, minlength=len(_USED)))))
        sv = values[single][by_letter]
        sl_sorted = sl[by_letter]
        for c in _USED:
            i = _LETTER_INDEX[c]
            lo, hi = bounds[i], bounds[i + 1]
            if c in "GM" or lo == hi:
                P[c], V[c] = absent_p, absent_v
                continue
            pc = np.zeros(n_lines, dtype=bool)
            vc = np.full(n_lines, np.nan)
            pc[sl_sorted[lo:hi]] = True
            vc[sl_sorted[lo:hi]] = sv[lo:hi]
            P[c], V[c] = pc, vc
        return P, V, first

    def _spread_compiled(self, lidx, single, wline, values, n_lines):
        """:meth:`_spread` by one compiled loop (:func:`~trajgen.gcode.fastscan.spread`)."""
        row, present, value, first = spread(lidx, single, wline, values, len(_USED), n_lines)
        absent_p, absent_v = self._absent(n_lines)
        P: dict[str, np.ndarray] = {}
        V: dict[str, np.ndarray] = {}
        for c in _USED:
            r = int(row[_LETTER_INDEX[c]])
            if c in "GM" or r < 0:
                P[c], V[c] = absent_p, absent_v
            else:
                P[c], V[c] = present[r], value[r]
        return P, V, int(first)

    def _pauses(self, ml, m_int, mlines, done) -> np.ndarray:
        """Per move: the M code of the pause after it (-1 none); see ``Program.pause``.

        A pause on a line acts after the line's motion (LinuxCNC executes stops last in a block),
        so it belongs to the last move on or before its line; a pause before the first move of
        this chunk belongs to the last move of the chunks ``done``.
        """
        pause = np.full(len(mlines), -1, dtype=np.int16)
        sel = np.isin(m_int, PAUSE_CODES)
        if not np.any(sel):
            return pause
        owner = np.searchsorted(mlines, ml[sel], side="right") - 1
        codes = m_int[sel]
        pause[owner[owner >= 0]] = codes[owner >= 0]
        if np.any(owner < 0):
            earlier = [p for p in done if len(p["kind"])]
            if earlier:
                earlier[-1]["pause"][-1] = codes[owner < 0][-1]
                earlier[-1]["exact_stop"][-1] = True
            else:
                self.notes["pause (M0/M1/M60) before the first move: nothing to stop"] = None
        self.notes["M0/M1/M60 pauses: the machine stops and waits for cycle start"] = None
        return pause

    def _first(self, errors, mask, order, letter, msg):
        hit = np.flatnonzero(mask)
        if len(hit):
            ln = int(hit[0])
            errors.append((ln, order, lambda: self.error_at(ln, letter, msg)))

    # ------------------------------------------------------------------ arcs
_CHUNK_BYTES = 1 << 20  # lines are interpreted in chunks of about 1 MiB: memory stays flat
