"""Code tables: G codes as named enums (value = code x 10) with their modal groups and status in
the vectorised passes, M code groups, word letters."""

from __future__ import annotations

from enum import IntEnum

import numpy as np

class Group(IntEnum):
    """RS274NGC modal groups of G codes (LinuxCNC documentation, "Modal Groups")."""

    NON_MODAL = 0
    MOTION = 1
    PLANE = 2
    DISTANCE = 3
    ARC_DISTANCE = 4
    FEED_MODE = 5
    UNITS = 6
    CUTTER_COMP = 7
    TOOL_LENGTH = 8
    RETRACT = 10
    COORDINATE_SYSTEM = 12
    PATH_CONTROL = 13
    SPINDLE_MODE = 14
    LATHE_MODE = 15


class G(IntEnum):
    """G codes by name; the value is the code times 10 (G64 is 640, G59.3 is 593)."""

    __hash__ = int.__hash__  # C-level hashing: the sequential path tests codes in sets per line

    RAPID = 0
    LINE = 10
    ARC_CW = 20
    ARC_CCW = 30
    DWELL = 40
    CUBIC_SPLINE = 50
    QUADRATIC_SPLINE = 51
    NURBS = 52
    NURBS_END = 53
    LATHE_DIAMETER = 70
    LATHE_RADIUS = 80
    EXACT_STOP_BLOCK = 90
    SET_OFFSETS = 100
    POLAR_INTERPOLATION = 121
    POLAR_INTERPOLATION_OFF = 131
    POLAR_OFF = 150
    POLAR_ON = 160
    PLANE_XY = 170
    PLANE_UV = 171
    PLANE_XZ = 180
    PLANE_WU = 181
    PLANE_YZ = 190
    PLANE_VW = 191
    INCH = 200
    MM = 210
    HOME = 280
    SET_HOME = 281
    HOME_2 = 300
    SET_HOME_2 = 301
    SPINDLE_SYNC = 330
    RIGID_TAP = 331
    PROBE = 382
    PROBE_NO_ERROR = 383
    PROBE_AWAY = 384
    PROBE_AWAY_NO_ERROR = 385
    CUTTER_COMP_OFF = 400
    CUTTER_COMP_LEFT = 410
    CUTTER_COMP_LEFT_DYNAMIC = 411
    CUTTER_COMP_RIGHT = 420
    CUTTER_COMP_RIGHT_DYNAMIC = 421
    TOOL_LENGTH = 430
    TOOL_LENGTH_DYNAMIC = 431
    TOOL_LENGTH_ADD = 432
    TOOL_LENGTH_OFF = 490
    SCALING_OFF = 500
    SCALING = 510
    LOCAL_OFFSET = 520
    MACHINE_COORDINATES = 530
    G54 = 540
    G55 = 550
    G56 = 560
    G57 = 570
    G58 = 580
    G59 = 590
    G59_1 = 591
    G59_2 = 592
    G59_3 = 593
    EXACT_STOP = 610
    EXACT_PATH = 611
    BLEND = 640
    ROTATION = 680
    ROTATION_OFF = 690
    PECK_CHIP_BREAK = 730
    TAP_LEFT = 740
    THREADING = 760
    CYCLE_OFF = 800
    DRILL = 810
    DRILL_DWELL = 820
    PECK = 830
    TAP = 840
    BORE = 850
    BORE_SPINDLE_STOP = 860
    BACK_BORE = 870
    BORE_MANUAL = 880
    BORE_DWELL = 890
    ABSOLUTE = 900
    ARC_ABSOLUTE = 901
    INCREMENTAL = 910
    ARC_INCREMENTAL = 911
    AXIS_OFFSET = 920
    AXIS_OFFSET_RESET = 921
    AXIS_OFFSET_CLEAR = 922
    AXIS_OFFSET_RESTORE = 923
    INVERSE_TIME = 930
    UNITS_PER_MINUTE = 940
    UNITS_PER_REV = 950
    SURFACE_SPEED = 960
    SPINDLE_RPM = 970
    RETRACT_INITIAL = 980
    RETRACT_R = 990


def g_name(code: int) -> str:
    """``G64``, ``G59.3``: the text of a code*10."""
    return f"G{code // 10}" + (f".{code % 10}" if code % 10 else "")


#: G codes of trajgen.gcode.canon (the vectorised passes hand a program that has one to it)
SEQUENTIAL = (
    G.CUBIC_SPLINE, G.QUADRATIC_SPLINE, G.NURBS, G.NURBS_END, G.SET_OFFSETS, G.HOME, G.SET_HOME,
    G.HOME_2, G.SET_HOME_2, G.LOCAL_OFFSET, G.MACHINE_COORDINATES, G.AXIS_OFFSET,
    G.AXIS_OFFSET_RESET, G.AXIS_OFFSET_CLEAR, G.AXIS_OFFSET_RESTORE, G.TOOL_LENGTH_DYNAMIC,
    G.TOOL_LENGTH_ADD, G.G55, G.G56, G.G57, G.G58, G.G59, G.G59_1, G.G59_2, G.G59_3,
    G.PECK_CHIP_BREAK, G.TAP_LEFT, G.DRILL, G.DRILL_DWELL, G.PECK, G.TAP, G.BORE,
    G.BORE_SPINDLE_STOP, G.BACK_BORE, G.BORE_MANUAL, G.BORE_DWELL, G.CUTTER_COMP_LEFT,
    G.CUTTER_COMP_RIGHT, G.CUTTER_COMP_LEFT_DYNAMIC, G.CUTTER_COMP_RIGHT_DYNAMIC,
    G.PROBE, G.PROBE_NO_ERROR, G.PROBE_AWAY, G.PROBE_AWAY_NO_ERROR,
)

# G codes of the vectorised passes: code -> (modal group, status, name). status: "ok", "ignore"
# (accepted, noted), "wcs" (work offset) or the message of the refusal.
_G: dict[int, tuple[int, str, str]] = {
    G.RAPID: (Group.MOTION, "ok", "rapid"), G.LINE: (Group.MOTION, "ok", "line"),
    G.ARC_CW: (Group.MOTION, "ok", "cw arc"), G.ARC_CCW: (Group.MOTION, "ok", "ccw arc"),
    G.DWELL: (Group.NON_MODAL, "ok", "dwell"),
    G.EXACT_STOP_BLOCK: (Group.NON_MODAL, "ok", "exact stop for one block"),
    G.PLANE_XY: (Group.PLANE, "ok", "XY plane"), G.PLANE_XZ: (Group.PLANE, "ok", "XZ plane"),
    G.PLANE_YZ: (Group.PLANE, "ok", "YZ plane"),
    G.ABSOLUTE: (Group.DISTANCE, "ok", "absolute"),
    G.INCREMENTAL: (Group.DISTANCE, "ok", "incremental"),
    G.ARC_ABSOLUTE: (Group.ARC_DISTANCE, "ok", "absolute arc centre"),
    G.ARC_INCREMENTAL: (Group.ARC_DISTANCE, "ok", "incremental arc centre"),
    G.INVERSE_TIME: (Group.FEED_MODE, "ok", "inverse time feed"),
    G.UNITS_PER_MINUTE: (Group.FEED_MODE, "ok", "units per minute feed"),
    G.INCH: (Group.UNITS, "ok", "inch"), G.MM: (Group.UNITS, "ok", "mm"),
    G.EXACT_STOP: (Group.PATH_CONTROL, "ok", "exact stop"),
    G.EXACT_PATH: (Group.PATH_CONTROL, "ok", "exact stop"),
    G.BLEND: (Group.PATH_CONTROL, "ok", "blending"),
    G.CYCLE_OFF: (Group.MOTION, "ok", "motion off"),
    G.CUTTER_COMP_OFF: (Group.CUTTER_COMP, "ignore", "G40 cutter compensation off"),
    G.TOOL_LENGTH_OFF: (Group.TOOL_LENGTH, "ignore", "G49 tool length offset off"),
    G.TOOL_LENGTH: (Group.TOOL_LENGTH, "ignore", "G43 tool length offset: coordinates are the "
                    "tool tip, the tool length comes from the machine file (no tool table given)"),
    G.SPINDLE_RPM: (Group.SPINDLE_MODE, "ignore", "G97 spindle speed mode"),
    G.SURFACE_SPEED: (Group.SPINDLE_MODE, "ignore", "G96 constant surface speed (spindle only)"),
    G.RETRACT_INITIAL: (Group.RETRACT, "ignore", "G98 canned cycle return level"),
    G.RETRACT_R: (Group.RETRACT, "ignore", "G99 canned cycle return level"),
    G.LATHE_DIAMETER: (Group.LATHE_MODE, "G7 lathe diameter mode is not supported", ""),
    G.LATHE_RADIUS: (Group.LATHE_MODE, "G8 lathe radius mode is not supported", ""),
    G.POLAR_INTERPOLATION: (Group.NON_MODAL,
                            "G12.1 polar coordinate interpolation is not supported", ""),
    G.POLAR_INTERPOLATION_OFF: (Group.NON_MODAL,
                                "G13.1 polar coordinate interpolation is not supported", ""),
    G.POLAR_OFF: (Group.NON_MODAL, "G15 polar coordinates are not supported (LinuxCNC's polar "
                  "words are @ and ^)", ""),
    G.POLAR_ON: (Group.NON_MODAL, "G16 polar coordinates are not supported (LinuxCNC's polar "
                 "words are @ and ^)", ""),
    G.PLANE_UV: (Group.PLANE, "G17.1 UV plane is not supported", ""),
    G.PLANE_WU: (Group.PLANE, "G18.1 WU plane is not supported", ""),
    G.PLANE_VW: (Group.PLANE, "G19.1 VW plane is not supported", ""),
    G.SPINDLE_SYNC: (Group.MOTION, "G33 spindle-synchronised motion is not supported", ""),
    G.RIGID_TAP: (Group.MOTION, "G33.1 rigid tapping is not supported", ""),
    G.CUTTER_COMP_LEFT: (Group.CUTTER_COMP, "G41 cutter radius compensation is not supported "
                         "(post-process with compensation in the CAM system)", ""),
    G.CUTTER_COMP_LEFT_DYNAMIC: (Group.CUTTER_COMP,
                                 "G41.1 cutter radius compensation is not supported", ""),
    G.CUTTER_COMP_RIGHT: (Group.CUTTER_COMP, "G42 cutter radius compensation is not supported "
                          "(post-process with compensation in the CAM system)", ""),
    G.CUTTER_COMP_RIGHT_DYNAMIC: (Group.CUTTER_COMP,
                                  "G42.1 cutter radius compensation is not supported", ""),
    G.SCALING_OFF: (Group.NON_MODAL, "G50 scaling is not supported", ""),
    G.SCALING: (Group.NON_MODAL, "G51 scaling is not supported", ""),
    G.ROTATION: (Group.NON_MODAL, "G68 coordinate rotation is not supported (LinuxCNC rotates "
                 "with G10 L2 R)", ""),
    G.ROTATION_OFF: (Group.NON_MODAL, "G69 coordinate rotation is not supported", ""),
    G.THREADING: (Group.MOTION, "G76 threading cycle is not supported (lathe)", ""),
    G.UNITS_PER_REV: (Group.FEED_MODE, "G95 feed per revolution is not supported", ""),
    G.G54: (Group.COORDINATE_SYSTEM, "wcs", "G54 work offset"),
}
for _code in SEQUENTIAL:  # never reached: the vectorised pass hands these programs on
    _motion = _code >= G.PECK_CHIP_BREAK or _code < G.SET_OFFSETS or \
        G.PROBE <= _code <= G.PROBE_AWAY_NO_ERROR
    _G[_code] = (Group.MOTION if _motion else Group.NON_MODAL,
                 f"internal: {g_name(_code)} in the vectorised pass", "")

_G_GROUP = np.full(1000, -1, dtype=np.int16)
# 1 supported, 2 ignored with a note, 3 work offset, 0 refused
_G_OK = np.zeros(1000, dtype=np.int8)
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

