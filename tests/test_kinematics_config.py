"""The typed [kinematics] table: every type's pydantic config (kinematics.<module>.<Type>Config),
the machine file's error line ``file: kinematics.<path>: message`` with the true path (nested keys
and list indices), the discriminated union's JSON schema, and the shipped machines built from
their configs with the same geometry as before the configs were typed."""

from __future__ import annotations

import ast
import copy
import json
import tomllib
from pathlib import Path

from typing import Literal

import numpy as np
import pytest
from pydantic import Field

import kinematics
from kinematics.base import Kinematics, as_poses
from kinematics.fields import KinematicsTable, Positive
from kinematics.config import KinematicsConfig, configs, validate_table
from trajgen import MachineConfigError, load_machine, machine_from_dict

from conftest import MACHINES

REFERENCE = Path(__file__).with_name("kinematics_reference.json")


def geometry(model):
    """Poses near the machine's home, their axes (IK) and the poses back (FK)."""
    k = len(model.pose_names)
    if hasattr(model, "limbs"):
        p0 = np.asarray(model.home, float)
    elif model.type == "robot":
        p0 = model.forward(model.home[None])[0]
    else:
        p0 = np.zeros(k)
        if "k" in model.pose_names:
            p0[model.pose_names.index("k")] = 1.0
    d = np.random.default_rng(7).uniform(-1, 1, (8, k))
    scale = np.array([5.0 if u == "mm" else (0.05 if u == "rad" else 0.1)
                      for u in model.pose_units])
    P = p0 + d * scale
    if "i" in model.pose_names:
        j = model.pose_names.index("i")
        P[:, j:j + 3] /= np.linalg.norm(P[:, j:j + 3], axis=1, keepdims=True)
    Q = model.inverse(P)
    return P, Q, model.forward(Q, guess=P)


SHIPPED = sorted(p.stem for p in MACHINES.glob("*.toml"))


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_machine_has_the_geometry_it_had_before_the_typed_config(name):
    """kinematics_reference.json holds IK and FK of 8 poses per machine (float.hex) and the
    model's describe(), written by the hand-validated from_config (commit d8f7ff0). On the CPU
    that wrote them they were bit-identical; the tolerances let another CPU's last digits pass
    (numpy dispatches sin / cos by CPU: on an AVX2 EPYC pmm_ring's base normal has 2.22e-16
    where the reference has 2.13e-16). The robot's IK is Newton's, stopped at its tip tolerance
    (``TOL_MM`` 1e-10 mm): there an ulp moves the wrist angle by up to 3e-11 rad, so its axes
    are compared to 1e-9."""
    ref = json.loads(REFERENCE.read_text())[name]
    model = load_machine(MACHINES / f"{name}.toml").kinematics
    _, Q, F = geometry(model)
    _assert_same_description(model.describe(), ast.literal_eval(ref["describe"]))
    want_q = np.array([float.fromhex(x) for x in ref["axes"]]).reshape(Q.shape)
    want_f = np.array([float.fromhex(x) for x in ref["poses"]]).reshape(F.shape)
    np.testing.assert_allclose(Q, want_q, rtol=0, atol=1e-9 if model.type == "robot" else 1e-12)
    np.testing.assert_allclose(F, want_f, rtol=0, atol=1e-12)


def _assert_same_description(got, want, where="describe()"):
    """Equal structure and strings; numbers equal to 1e-12."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and set(got) == set(want), where
        for key in want:
            _assert_same_description(got[key], want[key], f"{where}[{key!r}]")
    elif isinstance(want, (list, tuple)):
        assert isinstance(got, (list, tuple)) and len(got) == len(want), where
        for k, (g, w) in enumerate(zip(got, want)):
            _assert_same_description(g, w, f"{where}[{k}]")
    elif isinstance(want, float) or isinstance(got, float):
        assert abs(float(got) - float(want)) <= 1e-12, (where, got, want)
    else:
        assert got == want, (where, got, want)


@pytest.mark.parametrize("name", SHIPPED)
def test_the_union_validates_every_shipped_table_into_its_class_config(name):
    table = tomllib.loads((MACHINES / f"{name}.toml").read_text())["kinematics"]
    config = validate_table(table)
    assert type(config) is kinematics.model_class(table["type"]).Config
    assert type(KinematicsConfig.model_validate(table).root) is type(config)
    with pytest.raises(Exception):          # frozen
        config.type = "xyz"


# ------------------------------------------------------------------ one line per error
def _table(name: str) -> dict:
    return tomllib.loads((MACHINES / f"{name}.toml").read_text())


def _xyz() -> dict:
    table = _table("sato_xyc")
    table["kinematics"] = {"type": "xyz"}
    for key in ("servo", "twin", "compensation"):
        table.pop(key, None)
    del table["axes"]["C"]
    return table


def _set(path, value):
    """An edit of the [kinematics] table: set ``path`` (keys and list indices) to ``value``,
    or delete it when ``value`` is DELETE."""
    def edit(kin):
        *head, last = path
        for key in head:
            kin = kin[key]
        if value is DELETE:
            del kin[last]
        else:
            kin[last] = value
    return edit


DELETE = object()

# (machine file, edit, the error line after "machine.toml: ")
CASES = {
    "xyz": [
        (_xyz, _set(["rotation_center"], [0, 0]),
         "kinematics.rotation_center: unknown field for xyz kinematics (known: program, "
         "type)"),
        (_xyz, _set(["program"], 3), "kinematics.program: must be a table"),
    ],
    "xyc": [
        ("sato_xyc", _set(["rotation_centre"], [0, 0]), "kinematics.rotation_centre: unknown "
         "field for xyc kinematics (known: program, rotation_center, rotation_sign, type)"),
        ("sato_xyc", _set(["rotation_center"], [0, "a"]),
         "kinematics.rotation_center[1]: must be a finite number"),
        ("sato_xyc", _set(["rotation_center"], [1.0]),
         "kinematics.rotation_center: must be a list of 2 numbers"),
        ("sato_xyc", _set(["rotation_sign"], 2), "kinematics.rotation_sign: must be 1 or -1"),
    ],
    "trt-ac": [
        ("trt_ac", _set(["pivto"], [0, 0, 0]), "kinematics.pivto: unknown field for trt-ac "
         "kinematics (known: conventional_directions, pivot, program, tilt_limits, "
         "tool_axis_words, tool_length, type)"),
        ("trt_ac", _set(["conventional_directions"], 1),
         "kinematics.conventional_directions: must be true or false"),
        ("trt_ac", _set(["tilt_limits"], [30, -30]),
         "kinematics.tilt_limits: must be [min, max] with min < max"),
        ("trt_ac", _set(["tool_axis_words"], "euler"),
         'kinematics.tool_axis_words: must be "machine" or "tilt-torsion"'),
    ],
    "trt-bc": [
        ("trt_bc", _set(["pivot"], [0, 0]), "kinematics.pivot: must be a list of 3 numbers"),
        ("trt_bc", _set(["tool_length"], float("nan")),
         "kinematics.tool_length: must be a finite number"),
    ],
    "head-head": [
        ("head_head", _set(["table_offset"], [0, 0, 0]),
         "kinematics.table_offset: unknown field for head-head (it takes joint_offset)"),
        ("head_head", _set(["pivot_length"], "long"),
         "kinematics.pivot_length: must be a finite number"),
        ("head_head", _set(["pole_step_max"], 0), "kinematics.pole_step_max: must be > 0"),
        ("head_head", _set(["tilt"], "C"), 'kinematics.tilt: must be "A" or "B"'),
        ("head_head", _set(["preferred_branch"], "up"),
         'kinematics.preferred_branch: must be "positive" or "negative"'),
    ],
    "head-table": [
        ("head_table", _set(["joint_offset"], [0, 0, 0]),
         "kinematics.joint_offset: unknown field for head-table (it takes table_offset)"),
        ("head_table", _set(["c_sign"], 0.5), "kinematics.c_sign: must be 1 or -1"),
        ("head_table", _set(["table_offset", 2], True),
         "kinematics.table_offset[2]: must be a finite number"),
    ],
    "pmm": [
        ("pmm", _set(["limbs", 2, "bse"], [0, 0, 0]), "kinematics.limbs[2].bse: unknown field "
         "for kinematics.limbs[2] (known: base, kind, platform, stroke)"),
        ("pmm", _set(["limbs", 2, "platform"], DELETE),
         "kinematics.limbs[2].platform: missing (platform joint, tool frame, mm)"),
        ("pmm", _set(["limbs", 2, "base"], [0, 0, "z"]),
         "kinematics.limbs[2].base[2]: must be a finite number"),
        ("pmm", _set(["limbs", 2, "stroke"], [900, 100]),
         "kinematics.limbs[2].stroke: must be [min, max] with min < max"),
        ("pmm", _set(["limbs", 2, "kind"], "prism"),
         'kinematics.limbs[2].kind: must be "ups" or "ring"'),
        ("pmm", _set(["workspace", "tilt_max"], -1), "kinematics.workspace.tilt_max: must be > 0"),
        ("pmm", _set(["workspace", "tilt"], 30), "kinematics.workspace.tilt: unknown field for "
         "kinematics.workspace (known: a_max, b_max, c_max, tilt_max, x, y, z)"),
        ("pmm", _set(["home"], DELETE), "kinematics.home: missing (home pose [x, y, z, phi, "
         "theta]: TCP mm, tool axis in tilt-and-azimuth deg)"),
        ("pmm", lambda kin: kin["limbs"].pop(), "kinematics.limbs: a 5-DoF PMM needs 5 limbs, "
                                               "got 4"),
        ("pmm", _set(["side"], "left"), 'kinematics.side: must be "below" or "above"'),
    ],
    "pmm (ring limbs)": [
        ("pmm_ring", _set(["limbs", 1, "radius"], -5), "kinematics.limbs[1].radius: must be > 0"),
        ("pmm_ring", _set(["limbs", 1, "height"], DELETE), "kinematics.limbs[1].height: missing "
         "(ring height on the tool axis from the TCP, mm)"),
        ("pmm_ring", _set(["limbs", 1, "platform"], [0, 0, 0]), "kinematics.limbs[1].platform: "
         "unknown field for kinematics.limbs[1] (known: base, height, kind, radius, stroke)"),
    ],
    "hexapod": [
        ("hexapod", lambda kin: kin["base"].pop(),
         "kinematics.base: must be a list of six [x, y, z] points"),
        ("hexapod", _set(["platform", 3], [0, 0]),
         "kinematics.platform[3]: must be a list of 3 numbers"),
        ("hexapod", _set(["strok"], [0, 1]), "kinematics.strok: unknown field for hexapod "
         "kinematics (known: base, cond_max, home, limbs, platform, program, side, stroke, "
         "type, workspace)"),
        ("hexapod", _set(["home"], DELETE), "kinematics.home: missing (home pose [x, y, z, a, b, "
         "c]: TCP mm, roll-pitch-yaw deg)"),
        ("hexapod", _set(["cond_max"], -1.0), "kinematics.cond_max: must be > 0"),
    ],
    "urdf": [
        ("xyc_urdf", _set(["tool_fram"], "tip"), "kinematics.tool_fram: unknown field for urdf "
         "kinematics (known: axes, file, given, orientation, program, tool_frame, type, "
         "workpiece_frame)"),
        ("xyc_urdf", _set(["file"], DELETE), "kinematics.file: missing (the URDF file, relative "
         "to the machine file's folder)"),
        ("xyc_urdf", _set(["orientation"], "yes"), "kinematics.orientation: must be true or false"),
        ("xyc_urdf", _set(["axes"], []), "kinematics.axes: must not be empty"),
    ],
    "robot": [
        ("ur5_robot", _set(["axes"], DELETE), "kinematics.axes: missing (the joint names, in "
         "machine-axis order)"),
        ("ur5_robot", _set(["home"], [0, 0, 0]), "kinematics.home: must be a list of 6 numbers"),
        ("ur5_robot", _set(["tool_tip", 0], "x"),
         "kinematics.tool_tip[0]: must be a finite number"),
        ("ur5_robot", _set(["tool_axis"], [0, 0.0, 0]),
         "kinematics.tool_axis: must not be zero (a direction)"),
        ("ur5_robot", _set(["tool_axis_words"], "rpy"),
         'kinematics.tool_axis_words: must be one of "tilt-azimuth", "trt-ac", "trt-bc"'),
    ],
}


@pytest.mark.parametrize("machine, edit, line", [
    pytest.param(machine, edit, line, id=f"{kind}-{i}")
    for kind, cases in CASES.items() for i, (machine, edit, line) in enumerate(cases)])
def test_a_bad_table_gives_one_line_naming_the_field_path(machine, edit, line):
    table = machine() if callable(machine) else copy.deepcopy(_table(machine))
    edit(table["kinematics"])
    with pytest.raises(MachineConfigError) as info:
        machine_from_dict(table, "machine.toml", base_dir=MACHINES)
    assert str(info.value) == f"machine.toml: {line}"
    assert info.value.field == line.split(": ")[0] and "\n" not in str(info.value)


def test_every_type_has_a_case_of_each_kind_of_error():
    kinds = {k.split(" ")[0] for k in CASES}
    assert kinds == set(kinematics.REGISTRY)
    lines = [line for cases in CASES.values() for _, _, line in cases]
    for words in ("unknown field", "missing (", "must be a finite number", "must be > 0",
                  "must be 1 or -1", "min < max", "must be a list of"):
        assert any(words in line for line in lines), words


def test_a_misspelt_key_is_refused_as_it_was_before():
    table = copy.deepcopy(_table("trt_ac"))
    table["kinematics"]["tool_lenght"] = table["kinematics"].pop("tool_length")
    with pytest.raises(MachineConfigError, match=r"^machine.toml: kinematics.tool_lenght: "
                                                 r"unknown field for trt-ac kinematics"):
        machine_from_dict(table, "machine.toml")
    with pytest.raises(kinematics.KinematicsConfigError) as info:
        kinematics.from_config({"type": "pmm", "home": [0, 0, -1000, 0, 0], "cond_mx": 1e8,
                                "limbs": []})
    assert info.value.field == "cond_mx"


def test_a_key_left_out_takes_the_one_default_of_its_config():
    head = kinematics.from_config({"type": "head-head"})
    config = head.Config.model_validate({"type": "head-head"})
    assert head.pole_step_max == np.radians(config.pole_step_max) == np.radians(45.0)
    assert head.c_sign == 1.0 and kinematics.from_config({"type": "head-table"}).c_sign == -1.0
    trt = kinematics.from_config({"type": "trt-bc"})
    assert trt.sign == -1.0 and trt.tilt_limits is None and trt.tool_axis_words == "machine"


def test_the_json_schema_of_the_union_names_every_type_and_refuses_unknown_keys():
    schema = kinematics.config_schema()
    assert schema == KinematicsConfig.model_json_schema()
    mapping = schema["discriminator"]["mapping"]
    assert set(mapping) == set(kinematics.REGISTRY) == set(configs())
    for ref in set(mapping.values()):
        member = schema["$defs"][ref.split("/")[-1]]
        assert member["additionalProperties"] is False
    pmm = schema["$defs"]["PMMConfig"]["properties"]
    assert "mm" in pmm["home"]["description"] and "deg" in pmm["home"]["description"]
    assert "deg" in schema["$defs"]["HeadConfig"]["properties"]["pole_step_max"]["description"]


# ------------------------------------------------------------------ a new type: one class, one line
class XYConfig(KinematicsTable):
    """``[kinematics]`` of :class:`XY`."""

    type: Literal["xy"]
    scale: Positive = Field(1.0, description="axis mm per pose mm")


class XY(Kinematics):
    """A two-axis machine whose axes are the pose times ``scale`` (for the registry test)."""

    type = "xy"
    axis_names, axis_units = ("X", "Y"), ("mm", "mm")
    pose_names, pose_units = ("x", "y"), ("mm", "mm")
    program_words = {"X": "x", "Y": "y"}
    Config = XYConfig

    def __init__(self, scale: float = 1.0):
        self.scale = scale

    @classmethod
    def from_model(cls, config: XYConfig, base_dir=None) -> "XY":
        return cls(config.scale)

    def inverse(self, poses, guess=None):
        return as_poses(poses, 2) * self.scale

    def forward(self, axes, guess=None):
        return as_poses(axes, 2) / self.scale


def test_a_type_added_to_the_registry_is_validated_by_its_config_and_joins_the_union(
        monkeypatch):
    monkeypatch.setitem(kinematics.REGISTRY, "xy", f"{__name__}:XY")
    assert kinematics.from_config({"type": "xy", "scale": 2}).inverse([[1.0, 3.0]]).tolist() \
        == [[2.0, 6.0]]
    with pytest.raises(kinematics.KinematicsConfigError, match="^scale: must be > 0$"):
        kinematics.from_config({"type": "xy", "scale": 0})
    assert "xy" in kinematics.config_schema()["discriminator"]["mapping"]
    assert "xy" not in KinematicsConfig.model_json_schema()["discriminator"]["mapping"]
