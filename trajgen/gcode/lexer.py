"""Exact lexer for one G-code line: the slow path that locates and explains errors.

The parser in :mod:`trajgen.gcode` works on the whole file with regular expressions and numpy.
When those passes find a line they cannot read, this module reads that one line character by
character, with columns, and raises a :class:`GCodeError` that says precisely what is wrong.
It also evaluates constant bracket expressions (``I[25 - [0.0099 * sqrt[2]]]``) for the few lines
that have them.
"""

from __future__ import annotations

import math
import re

import numpy as np

from ..errors import GCodeError

__all__ = ["lex_line", "column_of", "format_number"]

#: LinuxCNC's polar coordinate words: @ radius, ^ angle (deg), in the XY plane
POLAR_LETTERS = "@^"
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)\Z")
_SPACES = " \t\f\v"

_FUNCTIONS = {
    "ABS": abs,
    "SQRT": None,  # checked for a negative argument below
    "SIN": lambda x: math.sin(math.radians(x)),
    "COS": lambda x: math.cos(math.radians(x)),
    "TAN": lambda x: math.tan(math.radians(x)),
    "ASIN": None,
    "ACOS": None,
    "EXP": math.exp,
    "LN": None,
    "ROUND": lambda x: float(math.floor(x + 0.5)),
    "FIX": lambda x: float(math.floor(x)),
    "FUP": lambda x: float(math.ceil(x)),
}
_LOGIC = ("EQ", "NE", "GT", "GE", "LT", "LE", "AND", "OR", "XOR")


def format_number(value: float) -> str:
    """A float as the shortest positional decimal text (never an exponent)."""
    return np.format_float_positional(value, unique=True, trim="-")


class _Expr:
    """Recursive-descent evaluator for a constant RS274NGC bracket expression."""

    def __init__(self, text: str, line: int, col: int):
        self.s = text
        self.i = 0
        self.line = line
        self.col = col  # column of the opening bracket

    def fail(self, msg: str) -> GCodeError:
        return GCodeError(self.line, self.col, msg)

    def peek(self, n: int = 1) -> str:
        return self.s[self.i:self.i + n]

    def bracketed(self) -> float:
        if self.peek() != "[":
            raise self.fail("expression: '[' expected")
        self.i += 1
        value = self.additive()
        if self.peek() != "]":
            rest = self.s[self.i:]
            for word in _LOGIC:
                if rest.startswith(word):
                    raise self.fail(f"not supported: logic and comparison in expressions ({word})")
            raise self.fail("expression: unbalanced brackets or unexpected "
                            f"{rest[:1]!r}" if rest else "expression: ']' missing")
        self.i += 1
        return value

    def additive(self) -> float:
        value = self.multiplicative()
        while self.peek() in ("+", "-") and self.peek():
            op = self.s[self.i]
            self.i += 1
            rhs = self.multiplicative()
            value = value + rhs if op == "+" else value - rhs
        return value

    def multiplicative(self) -> float:
        value = self.power()
        while True:
            if self.peek() == "*" and self.peek(2) != "**":
                self.i += 1
                value = value * self.power()
            elif self.peek() == "/":
                self.i += 1
                rhs = self.power()
                if rhs == 0:
                    raise self.fail("expression: division by zero")
                value = value / rhs
            elif self.peek(3) == "MOD":
                self.i += 3
                rhs = self.power()
                if rhs == 0:
                    raise self.fail("expression: MOD by zero")
                value = math.fmod(value, rhs)
            else:
                return value

    def power(self) -> float:
        base = self.unary()
        if self.peek(2) == "**":
            self.i += 2
            exponent = self.power()
            try:
                result = math.pow(base, exponent)
            except (OverflowError, ValueError):
                raise self.fail("expression: power out of range") from None
            return result
        return base

    def unary(self) -> float:
        if self.peek() in ("+", "-") and self.peek():
            op = self.s[self.i]
            self.i += 1
            value = self.unary()
            return -value if op == "-" else value
        return self.primary()

    def primary(self) -> float:
        c = self.peek()
        if c == "[":
            return self.bracketed()
        if c == "#":
            raise self.fail("not supported: # parameters")
        m = re.compile(r"\d+\.?\d*|\.\d+").match(self.s, self.i)
        if m:
            self.i = m.end()
            return float(m.group())
        m = re.compile(r"[A-Z]+").match(self.s, self.i)
        if m:
            name = m.group()
            if name == "ATAN":
                self.i = m.end()
                y = self.bracketed()
                if self.peek() != "/":
                    raise self.fail("expression: ATAN needs the form ATAN[y]/[x]")
                self.i += 1
                x = self.bracketed()
                return math.degrees(math.atan2(y, x))
            if name in _FUNCTIONS:
                self.i = m.end()
                arg = self.bracketed()
                return self.call(name, arg)
            if name in _LOGIC:
                raise self.fail(f"not supported: logic and comparison in expressions ({name})")
            raise self.fail(f"expression: unknown function or word {name!r}")
        raise self.fail(f"expression: unexpected {c!r}" if c else "expression: ']' missing")

    def call(self, name: str, arg: float) -> float:
        if name == "SQRT":
            if arg < 0:
                raise self.fail(f"expression: SQRT of a negative number ({arg:g})")
            return math.sqrt(arg)
        if name in ("ASIN", "ACOS"):
            if not -1 <= arg <= 1:
                raise self.fail(f"expression: {name} argument {arg:g} outside [-1, 1]")
            return math.degrees(math.asin(arg) if name == "ASIN" else math.acos(arg))
        if name == "LN":
            if arg <= 0:
                raise self.fail(f"expression: LN of a non-positive number ({arg:g})")
            return math.log(arg)
        try:
            return float(_FUNCTIONS[name](arg))
        except OverflowError:
            raise self.fail(f"expression: {name} overflows") from None


def _bad_char_message(ch: str) -> str:
    if ch == "#":
        return "not supported: # parameters"
    if ch == "[":
        return "expression '[' without a word letter before it"
    if ch in "$?~!":
        return f"not G-code: controller command '{ch}' (grbl system or real-time command?)"
    if ch == ")":
        return "')' without a matching '(' (comment not opened)"
    if ch == "=":
        return "not supported: assignments ('=') are Fanuc macro or parameter syntax"
    if ord(ch) > 126 or ord(ch) < 32:
        return f"bad character U+{ord(ch):04X}"
    return f"bad character {ch!r}"


def lex_line(raw: str, line: int) -> list[tuple[str, float, int]]:
    """Read one line into ``(letter, value, column)`` words, or raise :class:`GCodeError`.

    Columns are 1-based. Comments, ``%`` framing lines and block-deleted lines give no words.
    Constant bracket expressions are evaluated (trig in degrees, as RS274NGC); ``#`` parameters,
    O-word control flow and logic operators are refused with "not supported: ...".
    """
    words: list[tuple[str, float, int]] = []
    n = len(raw)
    i = 0
    while i < n and raw[i] in _SPACES:
        i += 1
    if i < n and raw[i] in "%/":
        return words
    first = True
    while i < n:
        ch = raw[i]
        if ch in _SPACES:
            i += 1
            continue
        if ch == ";":
            break
        if ch == "(":
            close = raw.find(")", i + 1)
            inner = raw.find("(", i + 1)
            if close < 0:
                raise GCodeError(line, i + 1, "unclosed comment: '(' without ')' on its line")
            if 0 <= inner < close:
                raise GCodeError(line, inner + 1, "nested comment: '(' inside a comment")
            i = close + 1
            continue
        col = i + 1
        up = ch.upper()
        if not ("A" <= up <= "Z" or up in POLAR_LETTERS):
            raise GCodeError(line, col, _bad_char_message(ch))
        i += 1
        if up == "O":
            rest = re.sub(r"\([^)]*\)|;.*", "", raw[i:]).strip()
            if first and re.fullmatch(r"\d+", rest.replace(" ", "")):
                return words  # a program number such as O0001 on its own line
            raise GCodeError(line, col, "not supported: O-word subroutines and control flow")
        first = False
        while i < n and raw[i] in _SPACES:
            i += 1
        if i < n and raw[i] == "[":
            start = i
            depth = 0
            while i < n:
                if raw[i] == "[":
                    depth += 1
                elif raw[i] == "]":
                    depth -= 1
                    if depth == 0:
                        break
                i += 1
            if depth != 0:
                raise GCodeError(line, start + 1, "expression: unbalanced brackets")
            text = re.sub(r"\s+", "", raw[start:i + 1]).upper()
            value = _Expr(text, line, start + 1).bracketed()
            i += 1
        elif i < n and raw[i] == "#":
            raise GCodeError(line, i + 1, "not supported: # parameters")
        else:
            start = i
            chars = []
            while i < n and (raw[i] in "+-.0123456789" or raw[i] in _SPACES):
                if raw[i] not in _SPACES:
                    chars.append(raw[i])
                i += 1
            text = "".join(chars)
            if not text:
                what = f"{raw[i]!r}" if i < n else "the end of the line"
                raise GCodeError(line, col, f"{up} word without a number (found {what})")
            if not _NUMBER.match(text):
                raise GCodeError(line, start + 1, f"malformed number {text!r} after {up}")
            value = float(text)
        if not math.isfinite(value):
            raise GCodeError(line, col, f"{up} word: value is not finite")
        words.append((up, value, col))
    return words


def column_of(raw: str, line: int, letter: str | None, nth: int = 0) -> int:
    """1-based column of the ``nth`` word ``letter`` in ``raw`` (1 when it cannot be found)."""
    if letter is None:
        return 1
    try:
        words = lex_line(raw, line)
    except GCodeError:
        return 1
    cols = [c for (w, _, c) in words if w == letter]
    return cols[nth] if nth < len(cols) else 1
