"""Deprecated location of the exact G-code lexer: use :mod:`trajgen.gcode.lexer`."""

from .gcode.lexer import column_of, format_number, lex_line  # noqa: F401

__all__ = ["lex_line", "column_of", "format_number"]
