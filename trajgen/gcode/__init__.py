"""G-code front end: RS274NGC programs (LinuxCNC's dialect) into a :class:`Program` of arrays.

Modules
-------
lexer
    The exact one-line lexer (columns, constant bracket expressions) that explains errors.
parser
    The vectorised whole-file passes: words, modal state, moves and arcs of a program without
    state that only a sequential reading can carry.

``from trajgen.gcode import Program, parse, AXES, ...`` is the public interface.
"""

from .lexer import column_of, format_number, lex_line
from .parser import (
    AXES, CCW, CW, DWELL, FEED_PER_MINUTE, INVERSE_TIME, KIND_NAMES, LINE, PAUSE_CODES,
    PLANE_AXES, RAPID, ROTARY, Program, parse,
)

__all__ = [
    "Program", "parse", "RAPID", "LINE", "CW", "CCW", "DWELL", "KIND_NAMES", "AXES",
    "FEED_PER_MINUTE", "INVERSE_TIME", "PLANE_AXES", "PAUSE_CODES", "ROTARY",
    "lex_line", "column_of", "format_number",
]
