"""G-code front end: RS274NGC programs (LinuxCNC's dialect) into a :class:`Program` of arrays.

Modules
-------
lexer
    The exact one-line lexer (columns, constant bracket expressions) that explains errors.
program
    :class:`Program`, the parsed arrays, and the move-kind constants.
scan
    Byte-level passes: cleaning, the line-shape check.
codes
    G and M code tables (named enums), word letters.
modal
    The modal state carried between chunks, forward fills.
collect
    The error collector: the earliest error in file order, by named priority.
arcs
    Arc centres and LinuxCNC's arc checks, vectorised over all arcs.
parser
    The vectorised whole-file passes: words, modal state, moves, for a program without the
    state that only a sequential reading can carry.
canon
    The sequential interpreter for the constructs that need it (work offsets, G10, G92, G52,
    G53, G28 / G30, tool length offsets, canned cycles, polar coordinates, splines, cutter
    radius compensation): it lowers them to plain absolute moves that the vectorised passes
    then read.
cutter
    Plane geometry of cutter radius compensation (G41 / G42) as LinuxCNC does it.
setup
    LinuxCNC's parameter file (``.var``) and tool table (``.tbl``).
linuxcnc
    The optional back end that reads a program through LinuxCNC's ``rs274``.

``from trajgen.gcode import Program, parse, AXES, ...`` is the public interface.
"""

from .lexer import column_of, format_number, lex_line
from .parser import parse
from .program import (
    AXES, CCW, CW, DWELL, FEED_PER_MINUTE, INVERSE_TIME, KIND_NAMES, LINE, PAUSE_CODES,
    PLANE_AXES, RAPID, ROTARY, Program,
)
from .setup import MachineSetup, Tool, read_tool_table, read_var_file

__all__ = [
    "Program", "parse", "RAPID", "LINE", "CW", "CCW", "DWELL", "KIND_NAMES", "AXES",
    "FEED_PER_MINUTE", "INVERSE_TIME", "PLANE_AXES", "PAUSE_CODES", "ROTARY",
    "lex_line", "column_of", "format_number", "MachineSetup", "Tool", "read_var_file",
    "read_tool_table",
]
