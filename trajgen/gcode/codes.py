"""Code tables of the vectorised passes: G codes (x10) with their modal group and status, M code
groups, word letters."""

from __future__ import annotations

import numpy as np

# G codes: code*10 -> (modal group, status, name). status: "ok", "ignore" (accepted, noted) or
# the message of the refusal. Groups as RS274NGC: 0 non-modal, 1 motion, 2 plane, 3 distance,
# 4 arc distance, 5 feed mode, 6 units, 7 cutter comp, 8 tool length, 10 canned return,
# 12 coordinate system, 13 path control, 14 spindle speed mode, 15 lathe diameter mode.
_G: dict[int, tuple[int, str, str]] = {
    0: (1, "ok", "rapid"), 10: (1, "ok", "line"), 20: (1, "ok", "cw arc"), 30: (1, "ok", "ccw arc"),
    40: (0, "ok", "dwell"), 90: (0, "ok", "exact stop for one block"),
    170: (2, "ok", "XY plane"), 180: (2, "ok", "XZ plane"), 190: (2, "ok", "YZ plane"),
    900: (3, "ok", "absolute"), 910: (3, "ok", "incremental"),
    901: (4, "ok", "absolute arc centre"), 911: (4, "ok", "incremental arc centre"),
    930: (5, "ok", "inverse time feed"), 940: (5, "ok", "units per minute feed"),
    200: (6, "ok", "inch"), 210: (6, "ok", "mm"),
    610: (13, "ok", "exact stop"), 611: (13, "ok", "exact stop"), 640: (13, "ok", "blending"),
    800: (1, "ok", "motion off"),
    400: (7, "ignore", "G40 cutter compensation off"),
    490: (8, "ignore", "G49 tool length offset off"),
    430: (8, "ignore", "G43 tool length offset: the tool length comes from the machine file"),
    970: (14, "ignore", "G97 spindle speed mode"),
    960: (14, "ignore", "G96 constant surface speed (spindle only)"),
    980: (10, "ignore", "G98 canned cycle return level"),
    990: (10, "ignore", "G99 canned cycle return level"),
    50: (1, "G5 cubic spline is not supported", ""),
    51: (1, "G5.1 quadratic spline is not supported", ""),
    52: (1, "G5.2 NURBS is not supported", ""),
    53: (1, "G5.3 NURBS is not supported", ""),
    70: (15, "G7 lathe diameter mode is not supported", ""),
    80: (15, "G8 lathe radius mode is not supported", ""),
    100: (0, "G10 setting offsets and tool data is not supported", ""),
    121: (0, "G12.1 polar coordinate interpolation is not supported", ""),
    131: (0, "G13.1 polar coordinate interpolation is not supported", ""),
    150: (0, "G15 polar coordinates are not supported", ""),
    160: (0, "G16 polar coordinates are not supported", ""),
    171: (2, "G17.1 UV plane is not supported", ""),
    181: (2, "G18.1 WU plane is not supported", ""),
    191: (2, "G19.1 VW plane is not supported", ""),
    280: (0, "G28 return to the reference position is not supported (remove it: trajgen works "
             "in workpiece coordinates)", ""),
    281: (0, "G28.1 setting the reference position is not supported", ""),
    300: (0, "G30 return to the reference position is not supported (remove it: trajgen works "
             "in workpiece coordinates)", ""),
    301: (0, "G30.1 setting the reference position is not supported", ""),
    330: (1, "G33 spindle-synchronised motion is not supported", ""),
    331: (1, "G33.1 rigid tapping is not supported", ""),
    382: (1, "G38.2 probing is not supported", ""),
    383: (1, "G38.3 probing is not supported", ""),
    384: (1, "G38.4 probing is not supported", ""),
    385: (1, "G38.5 probing is not supported", ""),
    410: (7, "G41 cutter radius compensation is not supported (post-process with compensation "
             "in the CAM system)", ""),
    411: (7, "G41.1 cutter radius compensation is not supported", ""),
    420: (7, "G42 cutter radius compensation is not supported (post-process with compensation "
             "in the CAM system)", ""),
    421: (7, "G42.1 cutter radius compensation is not supported", ""),
    431: (8, "G43.1 dynamic tool length offset is not supported", ""),
    432: (8, "G43.2 additional tool length offset is not supported", ""),
    500: (0, "G50 scaling is not supported", ""),
    510: (0, "G51 scaling is not supported", ""),
    520: (0, "G52 local coordinate offset is not supported", ""),
    530: (0, "G53 machine coordinates are not supported", ""),
    680: (0, "G68 coordinate rotation is not supported", ""),
    690: (0, "G69 coordinate rotation is not supported", ""),
    730: (1, "G73 canned drilling cycle is not supported", ""),
    760: (1, "G76 threading cycle is not supported", ""),
    920: (0, "G92 coordinate offsets are not supported", ""),
    921: (0, "G92.1 coordinate offsets are not supported", ""),
    922: (0, "G92.2 coordinate offsets are not supported", ""),
    923: (0, "G92.3 coordinate offsets are not supported", ""),
    950: (5, "G95 feed per revolution is not supported", ""),
}
for _code in range(540, 600, 10):
    _G[_code] = (12, "wcs", f"G{_code // 10} work offset")
for _code in (591, 592, 593):
    _G[_code] = (12, "wcs", f"G59.{_code % 10} work offset")
for _code in range(810, 900, 10):
    _G[_code] = (1, f"G{_code // 10} canned cycles are not supported", "")

_G_GROUP = np.full(1000, -1, dtype=np.int16)
_G_OK = np.zeros(1000, dtype=np.int8)  # 1 supported, 2 ignored with a note, 3 work offset, 0 refused
for _code, (_grp, _status, _name) in _G.items():
    _G_GROUP[_code] = _grp
    _G_OK[_code] = {"ok": 1, "ignore": 2, "wcs": 3}.get(_status, 0)

_M_GROUPS = {3: 7, 4: 7, 5: 7, 7: 8, 8: 8, 9: 8, 0: 4, 1: 4, 2: 4, 30: 4, 60: 4}
_M_GROUP_LUT = np.full(100, -1, dtype=np.int64)
for _code, _grp in _M_GROUPS.items():
    _M_GROUP_LUT[_code] = _grp
_IGNORED_LETTERS = {"S": "S (spindle speed)", "T": "T (tool select)", "D": "D (tool radius index)",
                    "H": "H (tool length index)"}
_UNKNOWN_LETTERS = {
    "E": "unknown word E: extruder axes (3-D printer G-code) are not supported",
    "U": "axis U is not supported (only X Y Z A B C)",
    "V": "axis V is not supported (only X Y Z A B C)",
    "W": "axis W is not supported (only X Y Z A B C)",
    "L": "L word is not supported (it belongs to G10 and canned cycles)",
    "O": "not supported: O-word subroutines and control flow",
    "G": "", "M": "",
}
_USED = "XYZABCIJKRPQFNSTDHGM"
_LETTER_INDEX = {c: i for i, c in enumerate(_USED)}
_LETTER_LUT = np.zeros(256, dtype=np.int16)
_KNOWN_LETTER = np.zeros(256, dtype=bool)
for _c, _i in _LETTER_INDEX.items():
    _LETTER_LUT[ord(_c)] = _i
    _KNOWN_LETTER[ord(_c)] = True

