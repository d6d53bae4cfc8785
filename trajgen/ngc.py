"""The NGC language in front of the vectorised parser: parameters, expressions and O-words.

:func:`expand` interprets LinuxCNC's RS274NGC language (LinuxCNC manual, "O Codes" and
"Parameters") and yields the program as flat lines, numbers only, each with the source line it
came from, in execution order: a loop body yields its lines on every pass, a subroutine on
every call. :func:`parse_ngc` runs the flat lines through :func:`trajgen.gcode.parse` and maps
every line number (moves and errors) back to the source. Programs without parameters,
expressions or O-words do not need this (:func:`needs_interpreter`) and keep the vectorised path.

What is interpreted, as LinuxCNC does it:

- numbered parameters ``#1``..``#5601`` (0 until set), named local ``#<name>`` (scope: the
  subroutine call, or the main program) and global ``#<_name>``; reading an unset named one is
  an error; indirect ``#[expr]`` and ``##n``;
- every parameter setting on a line takes effect after the whole line is read
  (``#1=2 #2=#1`` sets ``#2`` to the *old* ``#1``);
- expressions and functions (see :mod:`trajgen.ngc_expr`);
- ``o<n> sub``/``endsub [value]``/``return [value]``/``call [a1] [a2] ...`` (arguments in
  ``#1``..``#30`` of a fresh scope; the caller's ``#1``..``#30`` and named locals come back on
  return; ``#<_value>`` and ``#<_value_returned>`` hold the returned value; at most 9 nested
  calls, LinuxCNC's "Too many subroutine levels"); a subroutine may be defined after its call;
- ``if``/``elseif``/``else``/``endif``, ``while``/``endwhile``, ``do``/``while``,
  ``repeat``/``endrepeat``, ``break`` and ``continue``, with numbered or named O-words;
- M2 or M30 end the program, also inside a subroutine; a program that starts with ``%`` ends at
  the next ``%``;
- read-only system parameters that follow from the program itself: ``#<_metric>``,
  ``#<_imperial>``, ``#<_absolute>``, ``#<_incremental>``, ``#<_inverse_time>``,
  ``#<_units_per_minute>``, ``#<_units_per_rev>``, ``#<_ijk_absolute_mode>``, ``#<_plane>``,
  ``#<_motion_mode>``, ``#<_coord_system>``, ``#<_feed>``, ``#<_rpm>``, ``#<_call_level>``,
  ``#<_value>``, ``#<_value_returned>``; ``#5399`` (the M66 result) reads 0 unless given;
- machine parameters from the machine state the lines run so far leave, when the caller runs
  the lines as they come (``machine=``; :func:`trajgen.gcode.parse` does for a program that
  names one: ``trajgen.gcode.canon._Canon.parameter``): probe results ``#5061``-``#5070``,
  G28/G30 positions, G92 and work offsets ``#5161``-``#5390``, the tool ``#5400``, the current
  position ``#5420``-``#5425``;
- parameters that depend on the machine or on things trajgen does not track here (without
  ``machine=``: probe results, G28/G30 positions, G92 and work offsets ``#5161``-``#5390``, tool
  data ``#5400``-``#5413``, the current position ``#5420``-``#5428`` and ``#<_x>``..., HAL pins and
  INI values) are an error naming the parameter, unless the caller gives their values
  (``parameters=``).
"""

from __future__ import annotations

import array
import dataclasses
import gc
import re
from typing import Iterator

import numpy as np

from .errors import GCodeError
from .ngc_expr import (NUM_PARAMETERS, Fail, check_index, clean_line, compile_expression,
                       compile_line, compile_template, format_value, raw_column, shape_of)

__all__ = ["needs_interpreter", "expand", "parse_ngc", "MAX_LINES"]

#: default budget of executed lines (a loop that never ends is refused when it is spent)
MAX_LINES = 50_000_000
_MAX_CALL_LEVEL = 9            # LinuxCNC refuses the 10th nested call
_MAX_TEMPLATES = 20_000        # distinct line shapes kept compiled

_UPPER = bytes.maketrans(b"abcdefghijklmnopqrstuvwxyz", b"ABCDEFGHIJKLMNOPQRSTUVWXYZ")
_OWORD_PREFIX = re.compile(rb"/?(?:N[0-9.]+)?")            # what may stand before an O-word
_OWORD_AFTER = re.compile(rb"<|[0-9]+[A-Z]")               # a name, or a number and a keyword
_CODE_HASH = re.compile(r"[^(;]*(?:\([^)]*\)[^(;]*)*[#\[]")   # '#' or '[' outside comments
_SPECIAL = re.compile(r"[#\[Oo%/(;]|[Mm]")
_END_WORD = re.compile(r"M0*(?:2|30)(?![0-9.])")
_OWORD = re.compile(r"(?:N\d+\.?\d*)?O(\d+|<[^>]*>)(ENDSUB|SUB|CALL|RETURN|ELSEIF|ELSE|ENDIF|IF|"
                    r"ENDWHILE|WHILE|DO|ENDREPEAT|REPEAT|BREAK|CONTINUE)?")
_TRACKED = re.compile(r"#\s*<\s*_\s*(?:m\s*e\s*t|i\s*m\s*p|a\s*b\s*s\s*o|i\s*n\s*c|i\s*n\s*v|"
                      r"u\s*n\s*i\s*t|i\s*j\s*k|p\s*l\s*a|m\s*o\s*t|c\s*o\s*o|f\s*e\s*e|r\s*p\s*m)",
                      re.I)
_G_WORDS = re.compile(r"G(\d+\.?\d*)")
_F_WORD = re.compile(r"F([+-]?\d*\.?\d*)")
_S_WORD = re.compile(r"S([+-]?\d*\.?\d*)")

_NUMBERED_REFUSED = [
    (5061, 5070, "probe result"),
    (5161, 5169, "G28 position"),
    (5181, 5189, "G30 position"),
    (5210, 5219, "G92 offset"),
    (5220, 5220, "coordinate system number"),
    (5221, 5390, "work coordinate system offset"),
    (5400, 5413, "tool data"),
    (5420, 5428, "current position"),
]
_POSITION_NAMES = {"_X", "_Y", "_Z", "_A", "_B", "_C", "_U", "_V", "_W", "_ABS_X", "_ABS_Y",
                   "_ABS_Z", "_ABS_A", "_ABS_B", "_ABS_C", "_CURRENT_TOOL", "_CURRENT_POCKET",
                   "_SELECTED_TOOL", "_SELECTED_POCKET", "_TOOL_OFFSET"}


def needs_interpreter(text: str) -> bool:
    """Whether ``text`` uses the NGC language: ``#`` parameters, ``[`` expressions or O-words.

    One regular-expression search over the whole text. ``#`` and ``[`` inside comments do not
    count; an O-word counts when it has a keyword (``o100 sub``) or a name (``o<x>``), not a
    bare program number (``O0001``).

    Parameters
    ----------
    text : str
        The program text.

    Returns
    -------
    bool
    """
    # str.find and bytes.find run at memory speed; a regular-expression scan of a whole
    # file does not (about 0.3 s for 40 MB even for a one-character class)
    for ch in "#[":
        i = text.find(ch)
        while i >= 0:   # each line with a '#' or '[': is one outside its comments?
            start = text.rfind("\n", 0, i) + 1
            end = text.find("\n", i)
            end = len(text) if end < 0 else end
            if _CODE_HASH.match(text, start, end):
                return True
            i = text.find(ch, end)
    if "o" not in text and "O" not in text:
        return False
    data = b"\n" + text.encode("utf-8", "replace").translate(_UPPER, b" \t\f\v\r")
    j = data.find(b"O")
    while j >= 0:   # an O-word: at the start of its line (after '/' and an N number)
        start = data.rfind(b"\n", 0, j) + 1
        if _OWORD_PREFIX.fullmatch(data, start, j) and _OWORD_AFTER.match(data, j + 1):
            return True
        j = data.find(b"O", j + 1)
    return False


def expand(text: str, source: str | None = None, *, parameters: dict | None = None,
           max_lines: int = MAX_LINES, machine=None) -> Iterator[tuple[int, str]]:
    """Interpret the NGC language of ``text`` and yield its flat lines in execution order.

    Parameters
    ----------
    text : str
        The program text.
    source : str, optional
        File name for error messages.
    parameters : dict, optional
        Initial parameter values: ``{int: float}`` for numbered parameters, ``{"name": float}``
        (or ``"<name>"``) for named ones, e.g. ``{5221: 10.0, "_hal[x]": 1.0}``. A parameter
        given here may be read even when it is one trajgen cannot know offline.
    max_lines : int
        Budget of executed source lines (each pass of a loop counts its lines again); a program
        that spends it is refused (a loop that does not end).
    machine : object, optional
        The machine state as the lines yielded so far leave it: ``machine.parameter(n)`` gives
        the value of a machine parameter (probe results, offsets, homes, the current position,
        ...) or None when it does not know it (``trajgen.gcode.canon.lower_stream``, fed each
        yielded line before the next is asked for). Without it those parameters are refused.

    Yields
    ------
    (int, str)
        The 1-based source line and the flat line: words with plain numbers only (full
        precision, no exponent), no parameters, expressions, O-words or comments. Lines that
        only set parameters yield nothing; lines without any NGC construct are yielded as they
        are.

    Raises
    ------
    GCodeError
        ``file:line:col: message`` with LinuxCNC's message text where it has one.

    Examples
    --------
    >>> list(expand("#1=2\\no1 repeat [#1]\\nG1 X[#1*3]\\no1 endrepeat\\nM2"))
    [(3, 'G1X6.0'), (3, 'G1X6.0'), (5, 'M2')]
    """
    return _Interpreter(text, source, parameters, max_lines, machine).run()


def parse_ngc(source, **kw):
    """Parse a program that may use the NGC language into a :class:`trajgen.gcode.Program`.

    The program is expanded with :func:`expand` when :func:`needs_interpreter` says so; the
    flat lines go to :func:`trajgen.gcode.parse`. ``Program.line`` and the line of every error
    name the source line (a move made by a loop body names the body's line).

    Parameters
    ----------
    source : str, os.PathLike or bytes
        A file path or the program text.
    **kw
        ``parameters`` and ``max_lines`` go to :func:`expand`; the rest (``name``, ...) to
        :func:`trajgen.gcode.parse`.

    Returns
    -------
    Program

    Raises
    ------
    GCodeError, InputFileError
    """
    from . import gcode

    parameters = kw.pop("parameters", None)
    max_lines = kw.pop("max_lines", MAX_LINES)
    text, display, digest = _read(source, kw.get("name"))
    if not needs_interpreter(text):
        return gcode.parse(source, **kw)
    interp = _Interpreter(text, display, parameters, max_lines)
    flat: list[str] = []
    where = array.array("i")
    collecting = gc.isenabled()
    gc.disable()   # the compiled closures are long-lived: collecting them over and over is waste
    try:
        for line, words in interp.run():
            flat.append(words)
            where.append(line)
    finally:
        if collecting:
            gc.enable()
    kw["name"] = display
    try:
        program = gcode.parse("\n".join(flat) + "\n", **kw)
    except GCodeError as err:
        raise interp.map_error(err, flat, where) from None
    src = np.frombuffer(where, dtype=np.int32) if len(where) else np.zeros(0, np.int32)
    lines = np.asarray(program.line)
    mapped = src[np.clip(lines - 1, 0, max(len(src) - 1, 0))] if len(src) else lines
    notes = dict.fromkeys(_map_notes(program.notes, src))
    notes.update(interp.notes)
    changes = dict(line=mapped.astype(np.int32), notes=tuple(sorted(notes)), source=display,
                   sha256=digest)
    names = {f.name for f in dataclasses.fields(program)}
    if "lines" in names:
        changes["lines"] = interp.n_lines
    return dataclasses.replace(program, **{k: v for k, v in changes.items() if k in names})


# --------------------------------------------------------------------------- interpreter
class _Frame:
    """What a call saves of its caller."""

    __slots__ = ("ret", "numbered", "locals", "repeats", "label", "line")

    def __init__(self, ret, numbered, locals_, repeats, label, line):
        self.ret = ret
        self.numbered = numbered
        self.locals = locals_
        self.repeats = repeats
        self.label = label
        self.line = line


class _Interpreter:
    """One run of one program (the compiled lines are cached for loops and calls)."""

    def __init__(self, text: str, source: str | None, parameters: dict | None, max_lines: int,
                 machine=None):
        if text.startswith("\ufeff"):
            text = text[1:]
        if "\r" in text:
            text = text.replace("\r\n", "\n").replace("\r", "\n")
        self.lines = text.split("\n")
        if self.lines and self.lines[-1] == "":
            self.lines.pop()
        self.n_lines = len(self.lines)
        self.source = source
        self.max_lines = int(max_lines)
        self.P = [0.0] * NUM_PARAMETERS
        self.given: set = set()
        self.globals: dict[str, float] = {}
        self.locals: dict[str, float] = {}
        self.repeats: dict[int, int] = {}
        self.stack: list[_Frame] = []
        self.notes: dict[str, None] = {}
        self.value = 0.0
        self.value_returned = 0.0
        self.code: list = [None] * self.n_lines
        self.args: dict[int, tuple] = {}
        # modal state for the system parameters (tracked only when the program reads one)
        self.track = _TRACKED.search(text) is not None
        self.machine = machine  # see expand
        self.templates: dict[str, tuple] = {}   # line shape -> (items, cell)
        self.modal = {"units": 21.0, "dist": 90.0, "arc": 91.1, "feed_mode": 94.0,
                      "plane": 17.0, "motion": 80.0, "wcs": 54.0, "F": 0.0, "S": 0.0}
        for key, value in (parameters or {}).items():
            if isinstance(key, (int, np.integer)):
                n = int(key)
                if not 1 <= n < NUM_PARAMETERS:
                    raise ValueError(f"parameters: #{n} is out of range (1..{NUM_PARAMETERS - 1})")
                self.P[n] = float(value)
                self.given.add(n)
            else:
                name = str(key).strip().strip("<>").replace(" ", "").upper()
                (self.globals if name.startswith("_") else self.locals)[name] = float(value)
        self._structure(text)

    # ---------------------------------------------------------------- errors
    def fail(self, line0: int, offset: int, message: str) -> GCodeError:
        raw = self.lines[line0] if 0 <= line0 < self.n_lines else ""
        return GCodeError(line0 + 1, raw_column(raw, offset), message, self.source)

    def map_error(self, err: GCodeError, flat: list[str], where) -> GCodeError:
        """An error of the flat parse, located in the source."""
        k = err.line - 1
        if not 0 <= k < len(where):
            return GCodeError(self.n_lines, 1, err.msg, self.source)
        line0 = where[k] - 1
        col = err.col
        raw = self.lines[line0]
        try:
            s = clean_line(raw)
            items = compile_line(s, self) if ("#" in s or "[" in s) else None
        except Fail:
            items = None
        if items is not None:
            # the flat line is the line's words back to back: find the word at err.col
            text = flat[k]
            word = sum(1 for ch in text[:max(col, 1)] if ch.isalpha() or ch in "@^$") - 1
            offsets = [it[3] for it in items if it[2] is None]
            if 0 <= word < len(offsets):
                col = raw_column(self.lines[line0], offsets[word])
            else:
                col = 1
        return GCodeError(line0 + 1, col, err.msg, self.source)

    # ---------------------------------------------------------------- O-word structure
    def _structure(self, text: str):
        """Match every O-word with its block (LinuxCNC finds them by seeking the file)."""
        self.subs: dict[str, int] = {}
        self.ostmt: dict[int, tuple] = {}
        self.percent_end = None
        stack: list[list] = []   # [KIND, label, line0, members, rest]
        first = next((i for i, ln in enumerate(self.lines) if ln.strip()), None)
        if first is not None and self.lines[first].strip() == "%":
            # the closing '%' (at the start of a line; str.find, not a loop over the lines)
            after = sum(len(ln) + 1 for ln in self.lines[:first + 1])
            k = text.find("\n%", after - 1)
            self.percent_end = text.count("\n", 0, k) + 1 if k >= 0 else None
        for i in self._oword_lines(text):
            raw = self.lines[i]
            try:
                s = clean_line(raw)
            except Fail:
                continue  # reported when the line runs
            m = _OWORD.match(s)
            if not m:
                continue
            label = m.group(1)
            label = label[1:-1] if label.startswith("<") else str(int(label))
            kw = m.group(2)
            rest = s[m.end():]
            if kw is None:
                raise self.fail(i, m.start(1) - 1, "Unknown control command in o word")
            name = f"o<{label.lower()}>"
            what = f"{name} {kw.lower()}"
            top = stack[-1] if stack else None
            if kw == "SUB":
                if any(b[0] == "SUB" for b in stack):
                    raise self.fail(i, 0, f"{what}: a subroutine definition inside another")
                if label in self.subs:
                    raise self.fail(i, 0, f"{what}: subroutine defined twice (first on line "
                                          f"{self.subs[label] + 1})")
                self.subs[label] = i
                stack.append(["SUB", label, i, [], rest])
            elif kw in ("IF", "DO", "REPEAT") or (kw == "WHILE" and not (
                    top and top[0] == "DO" and top[1] == label)):
                stack.append([kw, label, i, [], rest])
            elif kw in ("ELSEIF", "ELSE"):
                if not top or top[0] != "IF" or top[1] != label:
                    raise self.fail(i, 0, f"{what}: not inside an {name} if")
                if top[3] and top[3][-1][1] == "ELSE":
                    raise self.fail(i, 0, f"{what} after {name} else")
                top[3].append((i, kw, rest))
            elif kw in ("BREAK", "CONTINUE"):
                loop = next((b for b in reversed(stack) if b[1] == label and
                             b[0] in ("WHILE", "DO", "REPEAT")), None)
                if loop is None:
                    raise self.fail(i, 0, f"{what}: not inside an {name} loop")
                loop[3].append((i, kw))
            elif kw == "RETURN":
                sub = next((b for b in reversed(stack) if b[0] == "SUB"), None)
                if sub is None or sub[1] != label:
                    raise self.fail(i, 0, f"{what}: not inside the {name} subroutine")
                self.ostmt[i] = ("return", label, rest)
            elif kw == "CALL":
                self.ostmt[i] = ("call", label, rest)
            else:  # a line that closes a block
                opens = {"ENDSUB": "SUB", "ENDIF": "IF", "ENDWHILE": "WHILE",
                         "ENDREPEAT": "REPEAT", "WHILE": "DO"}[kw]
                if not top or top[0] != opens or top[1] != label:
                    block = "a subroutine definition" if opens == "SUB" else \
                        f"an {name} {opens.lower()}"
                    raise self.fail(i, 0, f"not in {block}: '{what}'")
                _, _, start, members, first_rest = stack.pop()
                if opens == "SUB":
                    self.ostmt[start] = ("sub", i)
                    self.ostmt[i] = ("endsub", label, rest)
                    continue
                if opens == "IF":
                    chain = [(start, "IF", first_rest)] + members
                    self.ostmt[start] = ("if", chain, i)
                    for line, _, _ in members:
                        self.ostmt[line] = ("goto", i + 1)
                    self.ostmt[i] = ("nop",)
                    continue
                if opens == "WHILE":
                    self.ostmt[start] = ("while", i, first_rest)
                    self.ostmt[i] = ("goto", start)
                    again = start
                elif opens == "REPEAT":
                    self.ostmt[start] = ("repeat", i, first_rest)
                    self.ostmt[i] = ("endrepeat", start)
                    again = i
                else:  # do ... while
                    self.ostmt[start] = ("nop",)
                    self.ostmt[i] = ("dowhile", start, rest)
                    again = i
                for line, member in members:
                    self.ostmt[line] = ("break", start, i) if member == "BREAK" else \
                        ("continue", start, again)
        # lines inside a subroutine or a loop run more than once: only those keep their
        # compiled form (a straight program compiles, runs and forgets each line)
        depth = np.zeros(self.n_lines + 1, dtype=np.int32)
        for start, stmt in self.ostmt.items():
            end = {"sub": 1, "while": 1, "repeat": 1}.get(stmt[0]) and stmt[1]
            if stmt[0] == "dowhile":
                start, end = stmt[1], start
            if end:
                depth[start] += 1
                depth[end + 1] -= 1
        self.reused = np.cumsum(depth[:-1]).astype(bool).tolist()
        if stack:
            kind, label, line0, _, _ = stack[-1]
            raise self.fail(line0, 0, f"o<{label.lower()}> {kind.lower()} is never closed "
                                      f"(end of file)")

    def _oword_lines(self, text: str):
        """0-based indices of the lines that start with an O-word (found with bytes.find)."""
        data = b"\n" + text.encode("utf-8", "replace").translate(_UPPER, b" \t\f\v")
        line, last, previous = -1, 0, -1
        j = data.find(b"O")
        while j >= 0:
            start = data.rfind(b"\n", 0, j) + 1
            if _OWORD_PREFIX.fullmatch(data, start, j):
                line += data.count(b"\n", last, start)
                last = start
                if line != previous and line < self.n_lines:
                    previous = line
                    yield line
            end = data.find(b"\n", j)
            if end < 0:
                return
            j = data.find(b"O", end)

    # ---------------------------------------------------------------- parameter access
    def named_reader(self, name: str, at: int):
        """Closure reading ``#<name>`` (``name`` in upper case)."""
        shown = f"#<{name.lower()}>"
        if name.startswith("_"):
            glob = self.globals
            system = self._system(name, at, shown)

            def read_global():
                v = glob.get(name)
                return system() if v is None else v
            return read_global

        def read_local():
            try:
                return self.locals[name]
            except KeyError:
                raise Fail(at, f"Named parameter {shown} not defined") from None
        return read_local

    def _system(self, name: str, at: int, shown: str):
        modal = self.modal
        table = {
            "_METRIC": lambda: 1.0 if modal["units"] == 21.0 else 0.0,
            "_IMPERIAL": lambda: 1.0 if modal["units"] == 20.0 else 0.0,
            "_ABSOLUTE": lambda: 1.0 if modal["dist"] == 90.0 else 0.0,
            "_INCREMENTAL": lambda: 1.0 if modal["dist"] == 91.0 else 0.0,
            "_INVERSE_TIME": lambda: 1.0 if modal["feed_mode"] == 93.0 else 0.0,
            "_UNITS_PER_MINUTE": lambda: 1.0 if modal["feed_mode"] == 94.0 else 0.0,
            "_UNITS_PER_REV": lambda: 1.0 if modal["feed_mode"] == 95.0 else 0.0,
            "_IJK_ABSOLUTE_MODE": lambda: 1.0 if modal["arc"] == 90.1 else 0.0,
            "_PLANE": lambda: round(modal["plane"] * 10),
            "_MOTION_MODE": lambda: round(modal["motion"] * 10),
            "_COORD_SYSTEM": lambda: round(modal["wcs"] * 10),
            "_FEED": lambda: modal["F"],
            "_RPM": lambda: modal["S"],
            "_CALL_LEVEL": lambda: float(len(self.stack)),
            "_VALUE": lambda: self.value,
            "_VALUE_RETURNED": lambda: self.value_returned,
        }
        fn = table.get(name)
        if fn is not None:
            return fn
        if name in _POSITION_NAMES:
            message = (f"{shown}: the current position and tool are not tracked by trajgen's "
                       "interpreter (give it with parameters=)")
        elif name.startswith(("_HAL[", "_INI[")):
            message = (f"Named parameter {shown} not defined (HAL pins and INI values are not "
                       "available offline)")
        else:
            message = f"Named parameter {shown} not defined"

        def missing():
            raise Fail(at, message)
        return missing

    def exists_fn(self, name: str):
        """Closure for ``EXISTS[#<name>]``."""
        if name.startswith("_"):
            glob = self.globals
            known = self._system(name, 0, "")
            system = name in ("_METRIC", "_IMPERIAL", "_ABSOLUTE", "_INCREMENTAL",
                              "_INVERSE_TIME", "_UNITS_PER_MINUTE", "_UNITS_PER_REV",
                              "_IJK_ABSOLUTE_MODE", "_PLANE", "_MOTION_MODE", "_COORD_SYSTEM",
                              "_FEED", "_RPM", "_CALL_LEVEL", "_VALUE", "_VALUE_RETURNED")
            del known
            return lambda: 1.0 if system or name in glob else 0.0
        return lambda: 1.0 if name in self.locals else 0.0

    def number_reader(self, index, at: int):
        """Closure reading ``#index`` (an int, or a closure giving the index)."""
        P = self.P
        if not callable(index):
            refused = self._refused(index)
            if refused:
                def refuse():
                    return self._machine_value(index, at, refused)
                return refuse
            return lambda: P[index]

        def read_indirect():
            n = check_index(index(), at)
            refused = self._refused(n)
            if refused:
                return self._machine_value(n, at, refused)
            return P[n]
        return read_indirect

    def _machine_value(self, n: int, at: int, refused: str) -> float:
        """``#n``, a parameter only the machine knows, from :attr:`machine` at this point of
        the run; else the refusal ``refused``."""
        value = None if self.machine is None else self.machine.parameter(n)
        if value is None:
            if self.machine is not None and 5061 <= n <= 5070:
                refused = (f"parameter #{n} (probe result) is not known before a probe "
                           "(G38.2-G38.5) has run (give it with parameters=)")
            raise Fail(at, refused)
        return value

    def _refused(self, n: int) -> str | None:
        if n < 5061 or n in self.given:
            return None
        for lo, hi, what in _NUMBERED_REFUSED:
            if lo <= n <= hi:
                return (f"parameter #{n} ({what}) is not known offline: trajgen's interpreter "
                        "does not track it (give it with parameters=)")
        return None

    # ---------------------------------------------------------------- compile
    def _compile(self, line0: int):
        """The cached form of a line: the text itself when it needs no interpretation."""
        raw = self.lines[line0]
        if line0 in self.ostmt:
            return ("O",) + self.ostmt[line0]
        if line0 == self.percent_end:
            return ("end", None)
        if not _SPECIAL.search(raw):
            return raw if raw.strip() else ("skip",)
        try:
            s = clean_line(raw, self.notes)
        except Fail as exc:
            raise self.fail(line0, exc.offset, exc.message) from None
        if not s or s.startswith("%"):
            return ("skip",)
        if s.startswith("/"):
            self.notes["block-deleted lines ('/') skipped"] = None
            return ("skip",)
        if "#" not in s and "[" not in s:
            if s.startswith("O") or (s.startswith("N") and _OWORD.match(s)):
                m = _OWORD.match(s)
                if m and m.group(2) is None:
                    raise self.fail(line0, m.start(1) - 1, "Unknown control command in o word")
                raise self.fail(line0, 0, "O-word outside its block")
            return ("end", raw) if _END_WORD.search(s) else raw
        shape, texts = shape_of(s) if "\x00" not in s else (s, [])
        template = self.templates.get(shape)
        if template is None:
            try:
                template = compile_template(shape, self)
            except Fail:
                raise self._exact_error(line0) from None
            template = template + (_words_runner(template[0]),)
            if len(self.templates) < _MAX_TEMPLATES:
                self.templates[shape] = template
        items, cell, runner = template
        end = "M" in shape and any(it[2] is None and (
            (it[1] is None and _END_WORD.fullmatch(it[0])) or
            (it[1].__class__ is int and _END_WORD.fullmatch(it[0] + texts[it[1]])))
            for it in items)
        return ("L", items, end, cell, [float(t) for t in texts], texts, runner)

    def _exact_error(self, line0: int) -> GCodeError:
        """The error of a line, located exactly: the line compiled and run without template."""
        raw = self.lines[line0]
        try:
            items = compile_line(clean_line(raw), self)
            self._execute(items, (), dry=True)
        except Fail as exc:
            return self.fail(line0, exc.offset, exc.message)
        except ArithmeticError as exc:
            return self.fail(line0, 0, str(exc))
        return self.fail(line0, 0, "cannot read this line")

    @staticmethod
    def _compile_args(text: str, state, many: bool, cell: list | None):
        """The bracketed arguments ``text`` after an O-word keyword: values or closures."""
        out = []
        i = 0
        while i < len(text):
            if text[i] != "[":
                raise Fail(i, "Bad character used after the o-word command")
            v, i = compile_expression(text, state, i, cell)
            out.append(v)
            if not many and i < len(text):
                raise Fail(i, "Bad character used after the o-word command")
        return out

    def _arg_values(self, pc: int, rest: str, many: bool) -> list[float]:
        """The values of an O-word's arguments (compiled once per shape, like lines)."""
        entry = self.args.get(pc)
        if entry is None:
            shape, texts = shape_of(rest) if "\x00" not in rest else (rest, [])
            key = ("args", shape, many)
            template = self.templates.get(key)
            if template is None:
                cell: list = []
                try:
                    template = (self._compile_args(shape, self, many, cell), cell)
                except Fail:
                    self._exact_args(pc, rest, many)
                    raise
                if len(self.templates) < _MAX_TEMPLATES:
                    self.templates[key] = template
            entry = (template[0], template[1], [float(t) for t in texts])
            if self.reused[pc]:
                self.args[pc] = entry
        fns, cell, k = entry
        cell[:] = k
        try:
            return [v() if callable(v) else v for v in fns]
        except (Fail, ArithmeticError, ValueError):
            self._exact_args(pc, rest, many)
            raise

    def _exact_args(self, pc: int, rest: str, many: bool):
        """Raise the error of an O-word's arguments with its exact offset in the line."""
        base = len(clean_line(self.lines[pc])) - len(rest)
        try:
            for v in self._compile_args(rest, self, many, None):
                if callable(v):
                    v()
        except Fail as exc:
            raise Fail(exc.offset + base, exc.message) from None

    # ---------------------------------------------------------------- run
    def run(self) -> Iterator[tuple[int, str]]:
        """The generator behind :func:`expand`."""
        code = self.code
        lines_n = self.n_lines
        budget = self.max_lines
        track = self.track
        reused = self.reused
        pc = 0
        while pc < lines_n:
            budget -= 1
            if budget < 0:
                raise self.fail(pc, 0, f"the program runs more than {self.max_lines:,} lines "
                                       "(a loop that does not end?); raise max_lines if it is "
                                       "meant to")
            c = code[pc]
            if c is None:
                c = self._compile(pc)
                if reused[pc]:
                    code[pc] = c
            if c.__class__ is str:
                if track:
                    self._track(clean_line(c))
                yield pc + 1, c
                pc += 1
                continue
            kind = c[0]
            if kind == "L":
                c[3][:] = c[4]
                try:
                    text = c[6](c[5]) if c[6] is not None else self._execute(c[1], c[5])
                except (Fail, ArithmeticError):
                    raise self._exact_error(pc) from None
                if text:
                    if track:
                        self._track(text)
                    yield pc + 1, text
                if c[2]:
                    return
                pc += 1
            elif kind == "O":
                try:
                    pc = self._oword(pc, c)
                except Fail as exc:
                    raise self.fail(pc, exc.offset, exc.message) from None
                if pc < 0:
                    return
            elif kind == "skip":
                pc += 1
            else:  # "end": M2 / M30, or the closing '%'
                if c[1] is not None:
                    yield pc + 1, c[1]
                return

    def _execute(self, items, texts, dry: bool = False) -> str:
        """Evaluate one compiled line: its flat words; its parameter settings applied after
        (not when ``dry``: the line is only run to locate its error)."""
        out = []
        pending = None
        for prefix, fn, target, at in items:
            if target is None:
                if fn is None:
                    out.append(prefix)
                elif fn.__class__ is int:
                    out.append(prefix)
                    out.append(texts[fn])
                else:
                    out.append(prefix)
                    try:
                        out.append(format_value(fn()))
                    except ArithmeticError as exc:
                        raise Fail(at, str(exc)) from None
                continue
            kind, ref = target
            if kind == "named":
                scope = self.globals if ref.startswith("_") else self.locals
                if ref.startswith("_") and ref in _READ_ONLY:
                    raise Fail(at, f"Cannot set the read-only parameter #<{ref.lower()}>")
                if ref not in scope:
                    scope[ref] = 0.0   # LinuxCNC creates it when it reads the name
                key = (scope, ref)
            else:
                n = check_index(ref(), at) if callable(ref) else ref
                if n >= 5061 and self._refused(n) and n not in self.given:
                    raise Fail(at, f"setting #{n} is not supported: it changes machine state "
                                   "trajgen's interpreter does not track")
                key = (self.P, n)
            value = fn() if callable(fn) else fn
            if pending is None:
                pending = []
            pending.append((key, value))
        if pending and not dry:
            for (store, key), value in pending:
                store[key] = value
        return "".join(out)

    def _cond(self, pc: int, rest: str) -> float:
        args = self._arg_values(pc, rest, False)
        if not args:
            raise Fail(len(clean_line(self.lines[pc])), "Left bracket missing after the o-word "
                                                          "command")
        return args[0]

    def _oword(self, pc: int, c: tuple) -> int:
        """Run one O-word line; the next line to run (-1: the program ended)."""
        kind = c[1]
        if kind == "goto":
            return c[2]
        if kind == "nop":
            return pc + 1
        if kind == "sub":
            return c[2] + 1
        if kind == "if":
            for line, kw, rest in c[2]:
                if kw == "ELSE" or self._cond(line, rest) != 0.0:
                    return line + 1
            return c[3] + 1
        if kind == "while":
            return pc + 1 if self._cond(pc, c[3]) != 0.0 else c[2] + 1
        if kind == "dowhile":
            return c[2] + 1 if self._cond(pc, c[3]) != 0.0 else pc + 1
        if kind == "repeat":
            n = self._cond(pc, c[3])
            if n < 1:
                return c[2] + 1
            self.repeats[pc] = int(n)
            return pc + 1
        if kind == "endrepeat":
            start = c[2]
            left = self.repeats.get(start, 1) - 1
            if left > 0:
                self.repeats[start] = left
                return start + 1
            self.repeats.pop(start, None)
            return pc + 1
        if kind == "break":
            start, end = c[2], c[3]
            self.repeats.pop(start, None)
            return end + 1
        if kind == "continue":
            return c[3]   # the loop's closing line decides
        if kind == "call":
            return self._call(pc, c[2], c[3])
        if kind in ("return", "endsub"):
            rest = c[3]
            if rest:
                self.value = self._arg_values(pc, rest, False)[0]
                self.value_returned = 1.0
            if not self.stack:
                raise Fail(0, f"o<{c[2].lower()}> {kind}: not in a subroutine call")
            frame = self.stack.pop()
            self.P[1:31] = frame.numbered
            self.locals = frame.locals
            self.repeats = frame.repeats
            return frame.ret
        raise AssertionError(kind)

    def _call(self, pc: int, label: str, rest: str) -> int:
        start = self.subs.get(label)
        if start is None:
            raise Fail(0, f"EOF in file seeking o-word: o<{label.lower()}> (the program does not "
                          "define this subroutine)")
        if len(self.stack) >= _MAX_CALL_LEVEL:
            raise Fail(0, "Too many subroutine levels")
        values = self._arg_values(pc, rest, True)
        if len(values) > 30:
            raise Fail(0, "Too many arguments to a subroutine call (at most 30)")
        self.stack.append(_Frame(pc + 1, self.P[1:31], self.locals, self.repeats, label, pc))
        self.P[1:31] = values + [0.0] * (30 - len(values))
        self.locals = {}
        self.repeats = {}
        self.value_returned = 0.0
        return start + 1

    def _track(self, s: str):
        """Follow the modal codes behind the system parameters (G20/G21, G90/G91, ...)."""
        s = s.upper().replace(" ", "")
        modal = self.modal
        for g in _G_WORDS.findall(s):
            try:
                v = float(g)
            except ValueError:
                continue
            if v in (20.0, 21.0):
                modal["units"] = v
            elif v in (90.0, 91.0):
                modal["dist"] = v
            elif v in (90.1, 91.1):
                modal["arc"] = v
            elif v in (93.0, 94.0, 95.0):
                modal["feed_mode"] = v
            elif v in (17.0, 18.0, 19.0):
                modal["plane"] = v
            elif v in (0.0, 1.0, 2.0, 3.0, 80.0, 33.0, 38.2, 38.3, 38.4, 38.5) or \
                    81.0 <= v <= 89.0:
                modal["motion"] = v
            elif 54.0 <= v <= 59.3:
                modal["wcs"] = v
        for pattern, key in ((_F_WORD, "F"), (_S_WORD, "S")):
            m = pattern.search(s)
            if m:
                try:
                    modal[key] = float(m.group(1))
                except ValueError:
                    pass


def _words_runner(items):
    """A function ``run(texts) -> flat line`` for a template of words only (no settings).

    The template's items are joined by one generated expression instead of a loop over them:
    the per-line cost of the hot path. None for a line that sets parameters.
    """
    if any(target is not None for _, _, target, _ in items):
        return None
    env = {"fmt": format_value}
    terms = []
    for j, (prefix, fn, _, _) in enumerate(items):
        if fn is None:
            terms.append(repr(prefix))
        elif fn.__class__ is int:
            terms.append(f"{prefix!r} + texts[{int(fn)}]")
        else:
            env[f"f{j}"] = fn
            terms.append(f"{prefix!r} + fmt(f{j}())")
    exec("def run(texts):\n    return " + (" + ".join(terms) or "''") + "\n", env)  # noqa: S102
    return env["run"]


_READ_ONLY = {"_METRIC", "_IMPERIAL", "_ABSOLUTE", "_INCREMENTAL", "_INVERSE_TIME",
              "_UNITS_PER_MINUTE", "_UNITS_PER_REV", "_IJK_ABSOLUTE_MODE", "_PLANE",
              "_MOTION_MODE", "_COORD_SYSTEM", "_FEED", "_RPM", "_CALL_LEVEL", "_VALUE",
              "_VALUE_RETURNED"}


def _map_notes(notes, src):
    """Notes of the flat parse with their flat line numbers turned into source lines."""
    def repl(m):
        k = int(m.group(1)) - 1
        return f"line {src[k]}" if 0 <= k < len(src) else m.group()
    return [re.sub(r"line (\d+)", repl, n) for n in notes]


def _read(source, name):
    """(text, display name, sha256 of the bytes) of a path, bytes or program text: as the
    G-code front end reads them."""
    from .gcode.parser import read_source

    return read_source(source, name)
