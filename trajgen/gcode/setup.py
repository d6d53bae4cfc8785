"""The offline machine state LinuxCNC's interpreter reads at start: parameters and tool table.

LinuxCNC keeps work offsets, the G28/G30 home positions and the G92 offsets in numbered
parameters, saved between runs in a ``.var`` file (LinuxCNC documentation, "Parameters":
#5161-5169 G28 home, #5181-5189 G30 home, #5211-5219 G92 offsets, #5220 the active coordinate
system 1-9, #5221-5230 G54 X Y Z A B C U V W R, then 20 a system up to #5381-5390 for G59.3).
Tool lengths and diameters come from its tool table (``.tbl``: ``T1 P1 Z12.5 D6 ;comment``).

Here both are read into a :class:`MachineSetup` in internal units (mm, deg for the rotary
parameters, as in the files: LinuxCNC stores them in machine units; a metric machine is
assumed).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputFileError

__all__ = ["MachineSetup", "Tool", "read_var_file", "read_tool_table", "G5X_BASE", "G28_HOME",
           "G30_HOME", "G92_BASE", "ACTIVE_SYSTEM"]

G28_HOME = 5161
G30_HOME = 5181
G92_BASE = 5211
ACTIVE_SYSTEM = 5220
#: first parameter of coordinate system n (1 G54 ... 9 G59.3): G5X_BASE + 20 * (n - 1)
G5X_BASE = 5221
_AXIS_SLOTS = "XYZABC"  # slots 0-5 of every block of axis parameters (U V W follow, unused)


@dataclass(frozen=True)
class Tool:
    """One tool table entry: offsets in mm (``offset[0:3]`` X Y Z; A B C in deg), diameter mm."""

    number: int
    offset: tuple[float, ...] = (0.0,) * 6
    diameter: float = 0.0


@dataclass
class MachineSetup:
    """Numbered parameters (mm, deg) and tools the interpreter starts from.

    Attributes
    ----------
    params : dict of int to float
        LinuxCNC numbered parameters; missing ones are 0, as in LinuxCNC without a var file.
    tools : dict of int to Tool
        Tool table by tool number; a missing tool has zero offsets.
    sources : list of str
        Files read, for the notes.
    """

    params: dict[int, float] = field(default_factory=dict)
    tools: dict[int, Tool] = field(default_factory=dict)
    sources: list[str] = field(default_factory=list)

    def param(self, number: int) -> float:
        return float(self.params.get(number, 0.0))

    def axes(self, base: int) -> list[float]:
        """Parameters ``base`` .. ``base + 5`` (X Y Z A B C)."""
        return [self.param(base + k) for k in range(6)]

    def tool(self, number: int) -> Tool:
        return self.tools.get(int(number), Tool(int(number)))


def read_var_file(path) -> dict[int, float]:
    """LinuxCNC parameter file: one ``number value`` pair a line.

    Raises
    ------
    InputFileError
        ``file: line N: message`` for a line that is not two numbers.
    """
    text = _read_text(path)
    params: dict[int, float] = {}
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split(";")[0].strip()
        if not line:
            continue
        parts = line.split()
        try:
            if len(parts) < 2:
                raise ValueError
            params[int(parts[0])] = float(parts[1])
        except ValueError:
            raise InputFileError(str(path), f"line {n}: expected 'parameter value', found "
                                 f"{raw.strip()!r}") from None
    return params


_TOOL_WORD = re.compile(r"([A-Za-z])\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)")


def read_tool_table(path) -> dict[int, Tool]:
    """LinuxCNC tool table (``T<n> P<pocket> X.. Y.. Z.. A.. B.. C.. D<diameter> ;comment``).

    Raises
    ------
    InputFileError
        ``file: line N: message`` for an entry without a T word or with a malformed word.
    """
    text = _read_text(path)
    tools: dict[int, Tool] = {}
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split(";")[0].strip()
        if not line:
            continue
        words = {m.group(1).upper(): float(m.group(2)) for m in _TOOL_WORD.finditer(line)}
        if _TOOL_WORD.sub("", line).strip() or "T" not in words:
            raise InputFileError(str(path), f"line {n}: expected 'T<n> P<pocket> Z<length> "
                                 f"D<diameter>', found {raw.strip()!r}")
        number = int(words["T"])
        offset = tuple(words.get(a, 0.0) for a in _AXIS_SLOTS)
        tools[number] = Tool(number, offset, words.get("D", 0.0))
    return tools


def _read_text(path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputFileError(str(path), f"cannot read: {exc.strerror or exc}") from None
