"""Reading one RS274NGC line: comments, words, parameters and expressions, compiled to closures.

A line is compiled once (the first time it runs) into a list of items whose values are Python
closures over the interpreter's parameter storage; a loop body or a subroutine then runs its
compiled lines each time without reading the text again. Constant sub-expressions are folded
when the line is compiled, so ``X[25.4 * 2]`` costs nothing at run time.

The semantics are LinuxCNC's (``src/emc/rs274ngc/interp_read.cc`` and ``interp_execute.cc``,
documented in the LinuxCNC manual, "G-code overview: numbers, parameters, expressions"):

- binary operators in five levels, each left-associative: ``**``; ``*`` ``/`` ``MOD``;
  ``+`` ``-``; ``EQ NE GT GE LT LE``; ``AND OR XOR`` (so ``2**3**2`` is 64);
- a sign before a value binds tighter than any operator (``[-2**2]`` is 4);
- ``MOD`` is always non-negative (``fmod`` plus ``|b|`` when negative); ``EQ``, ``NE``, ``LE``
  and ``GE`` compare within 0.0001; logic operators give 1.0 or 0.0;
- functions in degrees: ``ABS ACOS ASIN ATAN[y]/[x] COS EXP FIX FUP LN ROUND SIN SQRT TAN``
  and ``EXISTS[#<name>]``; trigonometry is evaluated in extended precision, as LinuxCNC does with
  ``M_PIl``, so ``FIX[SIN[30] * 2]`` is 1 here too; ``ROUND`` rounds half away from zero.
"""

from __future__ import annotations

import math
import re

import numpy as np

__all__ = ["Fail", "clean_line", "raw_column", "compile_line", "compile_template",
           "compile_expression", "format_value", "shape_of", "NUM_PARAMETERS"]

NUM_PARAMETERS = 5602          # LinuxCNC's RS274NGC_MAX_PARAMETERS: #1 .. #5601
_TOLERANCE_EQUAL = 0.0001      # LinuxCNC's TOLERANCE_EQUAL (EQ, NE, LE, GE)
_INT_TOLERANCE = 0.0001        # read_integer_value: how close to an integer an index must be
_PI_L = np.longdouble("3.14159265358979323846264338327950288")
_180_L = np.longdouble(180)

_WS = str.maketrans("", "", " \t\r\f\v")
_COMMENT = re.compile(r"\([^()]*\)|;.*|[()]")
_NUMBER = re.compile(r"\d+\.?\d*|\.\d+")
_LITERAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?=[A-Z#@^$]|$)")
_BINARY = [("**", 6), ("*", 5), ("/", 5), ("MOD", 5), ("+", 4), ("-", 4),
           ("EQ", 3), ("NE", 3), ("GT", 3), ("GE", 3), ("LT", 3), ("LE", 3),
           ("AND", 2), ("OR", 2), ("XOR", 2)]
_BINARY_BY_FIRST: dict[str, list] = {}
for _name, _prec in _BINARY:
    _BINARY_BY_FIRST.setdefault(_name[0], []).append((_name, _prec))
_UNARY = ("ABS", "ACOS", "ASIN", "ATAN", "COS", "EXISTS", "EXP", "FIX", "FUP", "LN", "ROUND",
          "SIN", "SQRT", "TAN")
_SHAPE = re.compile(r"<[^>]*>|(?<![#\d.])(?:\d+\.?\d*|\.\d+)")
_SHAPE_SPLIT = re.compile(r"(?<![#\d.])(\d+\.?\d*|\.\d+)")
_NAME_WITH_DIGIT = re.compile(r"<[^>\d]*\d")
_HOLE = "\x00"
_MESSAGE_COMMENT = re.compile(r"\s*(DEBUG|PRINT|MSG|LOGOPEN|LOGAPPEND|LOGCLOSE|LOG|PROBEOPEN|"
                              r"PROBECLOSE|ABORT)\s*,?", re.I)


class Fail(Exception):
    """An error at ``offset`` (0-based, in the cleaned line) with LinuxCNC's ``message``."""

    def __init__(self, offset: int, message: str):
        super().__init__(message)
        self.offset = offset
        self.message = message


def clean_line(raw: str, notes: dict | None = None) -> str:
    """The line without comments and blanks, in upper case (LinuxCNC's own normalisation).

    ``(DEBUG, ...)``, ``(PRINT, ...)``, ``(MSG, ...)`` and the log/probe-file comments are
    recorded in ``notes`` (they print or write files on a controller; offline they are ignored).
    Raises :class:`Fail` for an unclosed or nested comment.
    """
    if "(" in raw or ";" in raw or ")" in raw:
        def drop(m):
            text = m.group()
            if text == "(":
                close = raw.find(")", m.end())
                nested = raw.find("(", m.end())
                if close < 0:
                    raise Fail(-m.start() - 1, "Unclosed comment found")
                raise Fail(-nested - 1 if 0 <= nested < close else -m.start() - 1,
                           "Nested comment found")
            if text == ")":
                raise Fail(-m.start() - 1, "Bad character used: ')' without '('")
            if notes is not None and text[0] == "(":
                kind = _MESSAGE_COMMENT.match(text, 1)
                if kind and (kind.group(1).upper() in ("DEBUG", "PRINT", "MSG")
                             and "," in text or kind.group(1).upper() not in
                             ("DEBUG", "PRINT", "MSG")):
                    notes[f"({kind.group(1).upper()}, ...) comments ignored (offline)"] = None
            return ""
        raw = _COMMENT.sub(drop, raw)
    # str.replace is many times faster than str.translate with deletions
    raw = raw.replace(" ", "")
    if "\t" in raw:
        raw = raw.replace("\t", "")
    if "\f" in raw or "\v" in raw or "\r" in raw:
        raw = raw.translate(_WS)
    return raw.upper()


def raw_column(raw: str, offset: int) -> int:
    """1-based column in ``raw`` of the character at ``offset`` of its cleaned text.

    A negative ``offset`` ``-k-1`` names raw index ``k`` directly (comment errors).
    """
    if offset < 0:
        return -offset
    kept = 0
    i = 0
    n = len(raw)
    while i < n:
        ch = raw[i]
        if ch == "(":
            close = raw.find(")", i)
            i = n if close < 0 else close + 1
            continue
        if ch == ";":
            break
        if ch not in " \t\r\f\v":
            if kept == offset:
                return i + 1
            kept += 1
        i += 1
    return max(1, min(n, i) + (1 if n else 0))


def format_value(value: float) -> str:
    """``value`` as the shortest decimal text that reads back as the same float, no exponent."""
    text = repr(value)
    if "e" in text or "n" in text:
        if not math.isfinite(value):
            raise ArithmeticError("Calculation resulted in 'not a number'" if value != value
                                  else "Calculation resulted in 'infinity'")
        text = np.format_float_positional(value, unique=True, trim="-")
    return text


# --------------------------------------------------------------------------- compiler
class _Line:
    """Recursive descent over one cleaned line (LinuxCNC's read_real_value & co.)."""

    def __init__(self, s: str, state, cell: list | None = None):
        self.s = s
        self.i = 0
        self.st = state
        self.cell = cell      # template mode: each hole reads the line's number from here
        self.holes = len(cell) if cell is not None else 0

    def hole(self):
        """The closure reading the next number of a template line."""
        cell, k = self.cell, self.holes
        self.holes += 1
        cell.append(0.0)
        self.i += 1
        return lambda: cell[k]

    # ---- values
    def value(self):
        s, i = self.s, self.i
        if i >= len(s):
            raise Fail(i, "No characters found in reading real value")
        c = s[i]
        if c == "[":
            return self.bracket()
        if c == "#":
            return self.parameter()
        if c == "-" or c == "+":
            self.i += 1
            v = self.value()
            if c == "+":
                return v
            if not callable(v):
                return -v
            return lambda: -v()
        if "A" <= c <= "Z":
            return self.unary()
        if c == _HOLE and self.cell is not None:
            return self.hole()
        m = _NUMBER.match(s, i)
        if not m:
            raise Fail(i, "Bad number format")
        self.i = m.end()
        return float(m.group())

    def bracket(self):
        start = self.i
        self.i += 1
        v = self.expression(1)
        if self.i >= len(self.s):
            raise Fail(start, "Unclosed expression")
        if self.s[self.i] != "]":
            raise self.unknown_operation()
        self.i += 1
        return v

    def unknown_operation(self) -> Fail:
        c = self.s[self.i]
        if c in "AEGLMNOX":
            return Fail(self.i, f"Unknown operation name starting with {c}")
        return Fail(self.i, "Unknown operation")

    def expression(self, min_prec: int):
        lhs = self.value()
        s = self.s
        while self.i < len(s) and s[self.i] != "]":
            op = None
            for name, prec in _BINARY_BY_FIRST.get(s[self.i], ()):
                if s.startswith(name, self.i):
                    op = (name, prec)
                    break
            if op is None:
                raise self.unknown_operation()
            if op[1] < min_prec:
                return lhs
            at = self.i
            self.i += len(op[0])
            rhs = self.expression(op[1] + 1)
            lhs = _binary(op[0], lhs, rhs, at)
        return lhs

    def unary(self):
        s, at = self.s, self.i
        name = next((u for u in _UNARY if s.startswith(u, at)), None)
        if name is None:
            c = s[at]
            if c in "ACEFLRST":
                raise Fail(at, f"Unknown word starting with {c}")
            raise Fail(at, "Unknown word where unary operation could be")
        self.i += len(name)
        if not s.startswith("[", self.i):
            raise Fail(self.i, "Left bracket missing after unary operation name")
        if name == "EXISTS":
            self.i += 1
            if not s.startswith("#<", self.i):
                raise Fail(self.i, "EXISTS needs a named parameter: EXISTS[#<name>]")
            self.i += 1
            pname = self.name()
            if not s.startswith("]", self.i):
                raise Fail(self.i, "Unclosed expression")
            self.i += 1
            return self.st.exists_fn(pname)
        arg = self.bracket()
        if name == "ATAN":
            if not s.startswith("/", self.i):
                raise Fail(self.i, "Slash missing after first ATAN argument")
            self.i += 1
            if not s.startswith("[", self.i):
                raise Fail(self.i, "Left bracket missing after slash with ATAN")
            arg2 = self.bracket()
            return _fold(_atan, (arg, arg2), at)
        return _fold(_FUNCTIONS[name], (arg,), at)

    def name(self) -> str:
        """A ``<name>`` at the cursor (the '<' included); the name in upper case."""
        end = self.s.find(">", self.i)
        if end < 0:
            raise Fail(self.i, "Named parameter not terminated")
        name = self.s[self.i + 1:end]
        if not name:
            raise Fail(self.i, "Named parameter has no name")
        self.i = end + 1
        return name

    def parameter(self):
        at = self.i
        self.i += 1
        s = self.s
        if s.startswith("<", self.i):
            return self.st.named_reader(self.name(), at)
        index = self.index()
        return self.st.number_reader(index, at)

    def index(self):
        """The index after '#': a constant int (checked) or a closure giving a float."""
        s, at = self.s, self.i
        if at >= len(s):
            raise Fail(at, "No characters found in reading real value")
        c = s[at]
        if c == "[":
            v = self.bracket()
        elif c == "#":
            v = self.parameter()
        else:
            m = _NUMBER.match(s, at)
            if not m:
                raise Fail(at, "Bad number format")
            self.i = m.end()
            v = float(m.group())
        if callable(v):
            return v
        return check_index(v, at)

    # ---- a whole line
    def items(self):
        """``[(prefix, fn, target, offset)]`` of the line; see :func:`compile_line`."""
        s = self.s
        out = []
        n = len(s)
        while self.i < n:
            c = s[self.i]
            at = self.i
            if c == "#":
                self.i += 1
                if s.startswith("<", self.i):
                    target = ("named", self.name())
                else:
                    target = ("number", self.index())
                if not s.startswith("=", self.i):
                    raise Fail(self.i, "Equal sign missing in parameter setting")
                self.i += 1
                out.append((None, self.value(), target, at))
                continue
            if not ("A" <= c <= "Z" or c in "@^$"):   # @ ^ polar words, $ spindle
                raise Fail(at, "Bad character used")
            self.i += 1
            if self.cell is not None:
                j = self.i + (1 if s.startswith(("+", "-"), self.i) else 0)
                if s.startswith(_HOLE, j) and (j + 1 == n or s[j + 1] in _FOLLOWS):
                    # a plain number after the letter: the line's own text is emitted
                    out.append((c + s[self.i:j], self.holes, None, at))
                    self.holes += 1
                    self.cell.append(0.0)
                    self.i = j + 1
                    continue
            m = _LITERAL.match(s, self.i)
            if m:
                self.i = m.end()
                out.append((c + m.group(), None, None, at))
                continue
            v = self.value()
            if callable(v):
                out.append((c, v, None, at))
            else:
                try:
                    out.append((c + format_value(v), None, None, at))
                except ArithmeticError as exc:
                    raise Fail(at, str(exc)) from None
        return out


_FOLLOWS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZ#@^$")


def shape_of(s: str) -> tuple[str, list[str]]:
    """A cleaned line with its numbers taken out (``\\x00`` each) and the numbers' texts.

    Lines that differ only in their numbers share one compiled template; parameter numbers
    (``#12``) and names stay part of the shape.
    """
    if "<" not in s or not _NAME_WITH_DIGIT.search(s):
        parts = _SHAPE_SPLIT.split(s)
        return _HOLE.join(parts[0::2]), parts[1::2]
    texts: list[str] = []

    def take(m):
        t = m.group()
        if t[0] == "<":
            return t
        texts.append(t)
        return _HOLE
    return _SHAPE.sub(take, s), texts


def compile_template(shape: str, state) -> tuple[list, list]:
    """(items, cell) of a line shape: the items read the line's numbers from ``cell``.

    Items are those of :func:`compile_line`, except that a word whose value is a plain number
    has ``fn`` an int: the index of its text among the line's numbers (emitted as written).
    """
    cell: list = []
    return _Line(shape, state, cell).items(), cell


def check_index(v: float, at: int) -> int:
    """A parameter number as LinuxCNC's read_integer_value and range check accept it."""
    n = round(v)
    if abs(v - n) > _INT_TOLERANCE:
        raise Fail(at, "Non integer value for integer")
    if not 1 <= n < NUM_PARAMETERS:
        raise Fail(at, "Parameter number out of range")
    return int(n)


def compile_expression(s: str, state, start: int = 0, cell: list | None = None):
    """A bracketed expression of ``s`` at ``start``: (value or closure, end offset).

    With ``cell``, ``s`` is a shape (:func:`shape_of`) whose numbers are read from ``cell``.
    """
    p = _Line(s, state, cell)
    p.i = start
    v = p.bracket()
    return v, p.i


def compile_line(s: str, state) -> list:
    """Items of a cleaned non-O-word line, in line order.

    Each item is ``(prefix, fn, target, offset)``: a word has ``target`` None and emits
    ``prefix`` followed by ``format_value(fn())`` (``fn`` None: ``prefix`` is the whole word); a
    parameter setting has ``prefix`` None, ``target`` ``("named", NAME)`` or ``("number", index)``
    (``index`` an int or a closure) and the value closure or constant ``fn``.
    """
    return _Line(s, state).items()


# --------------------------------------------------------------------------- operators
def _fold(fn, args, at):
    """``fn(*args)`` now if every argument is constant (errors left for run time), else a
    closure; arithmetic errors become :class:`Fail` at ``at``."""
    if not any(callable(a) for a in args):
        try:
            return fn(*args)
        except Fail:
            pass
        except (ArithmeticError, ValueError):
            pass
    getters = [a if callable(a) else (lambda a=a: a) for a in args]
    if len(getters) == 1:
        g = getters[0]

        def one():
            try:
                return fn(g())
            except (ArithmeticError, ValueError):
                raise Fail(at, _arith_message(fn)) from None
        return one
    g1, g2 = getters

    def two():
        try:
            return fn(g1(), g2())
        except (ArithmeticError, ValueError):
            raise Fail(at, _arith_message(fn)) from None
    return two


def _arith_message(fn) -> str:
    return _MESSAGES.get(fn, "Calculation resulted in 'not a number'")


def _div(a, b):
    if b == 0.0:
        raise ZeroDivisionError
    return a / b


def _mod(a, b):
    r = math.fmod(a, b)
    return r + abs(b) if r < 0.0 else r


def _pow(a, b):
    if a < 0.0 and math.floor(b) != b:
        raise ValueError
    return math.pow(a, b)


def _eq(a, b):
    return 1.0 if abs(a - b) < _TOLERANCE_EQUAL else 0.0


def _ne(a, b):
    return 1.0 if abs(a - b) >= _TOLERANCE_EQUAL else 0.0


def _le(a, b):
    return 1.0 if abs(a - b) < _TOLERANCE_EQUAL or a <= b else 0.0


def _ge(a, b):
    return 1.0 if abs(a - b) < _TOLERANCE_EQUAL or a >= b else 0.0


_OPS = {
    "/": _div, "MOD": _mod, "**": _pow,
    "EQ": _eq, "NE": _ne, "LE": _le, "GE": _ge,
    "GT": lambda a, b: 1.0 if a > b else 0.0,
    "LT": lambda a, b: 1.0 if a < b else 0.0,
    "AND": lambda a, b: 0.0 if a == 0.0 or b == 0.0 else 1.0,
    "OR": lambda a, b: 1.0 if a != 0.0 or b != 0.0 else 0.0,
    "XOR": lambda a, b: 1.0 if (a == 0.0) != (b == 0.0) else 0.0,
}


def _binary(op: str, a, b, at: int):
    ca, cb = callable(a), callable(b)
    if op in ("+", "-", "*"):
        if not ca and not cb:
            return a + b if op == "+" else (a - b if op == "-" else a * b)
        # the hot operators get closures of their own (no extra call per evaluation)
        if op == "+":
            if not cb:
                return lambda: a() + b
            if not ca:
                return lambda: a + b()
            return lambda: a() + b()
        if op == "-":
            if not cb:
                return lambda: a() - b
            if not ca:
                return lambda: a - b()
            return lambda: a() - b()
        if not cb:
            return lambda: a() * b
        if not ca:
            return lambda: a * b()
        return lambda: a() * b()
    return _fold(_OPS[op], (a, b), at)


def _trig(f):
    def g(x):
        return float(f(np.longdouble(x) * _PI_L / _180_L))
    return g


def _arc(f, name):
    def g(x):
        if x < -1.0 or x > 1.0:
            raise ValueError(name)
        return float(f(np.longdouble(x)) * _180_L / _PI_L)
    return g


def _atan(y, x):
    return float(np.arctan2(np.longdouble(y), np.longdouble(x)) * _180_L / _PI_L)


def _ln(x):
    if x <= 0.0:
        raise ValueError
    return math.log(x)


def _sqrt(x):
    if x < 0.0:
        raise ValueError
    return math.sqrt(x)


def _round(x):
    return float(math.trunc(x + (-0.5 if x < 0.0 else 0.5)))


_FUNCTIONS = {
    "ABS": abs, "ACOS": _arc(np.arccos, "ACOS"), "ASIN": _arc(np.arcsin, "ASIN"),
    "COS": _trig(np.cos), "SIN": _trig(np.sin), "TAN": _trig(np.tan),
    "EXP": math.exp, "FIX": lambda x: float(math.floor(x)), "FUP": lambda x: float(math.ceil(x)),
    "LN": _ln, "ROUND": _round, "SQRT": _sqrt,
}
_MESSAGES = {
    _div: "Attempt to divide by zero",
    _pow: "Attempt to raise negative to non-integer power",
    _FUNCTIONS["ACOS"]: "Argument to acos out of range",
    _FUNCTIONS["ASIN"]: "Argument to asin out of range",
    _ln: "Zero or negative argument to ln",
    _sqrt: "Negative argument to sqrt",
    _FUNCTIONS["EXP"]: "Calculation resulted in 'infinity'",
}
