"""Golden files: every shipped toolpath converted by every retime method on its machine,
compared as numbers within the method's tolerance and the header field by field
(tests/golden.py states the tolerances and why).

The goldens are made at a 10 ms servo period to keep them small; ``pytest --update-golden``
rewrites them and prints what changed (review the diff in the same commit).
"""

from __future__ import annotations

import pytest

import trajgen

from conftest import GOLDEN, TOOLPATHS, toolpath, compare_golden  # noqa: E402

from conftest import MACHINES

#: each shipped toolpath and the machine it is made for (None: the default machine)
TOOLPATH_MACHINES = {
    "sato_3axis_nonuniform": None,
    "sato_xc_circle": None,
    "sato_ellipse": None,
    "pmm_rtcp_sweep": "pmm.toml",
    "pmm_rabbit": "pmm.toml",
}
GOLDEN_PERIOD = 0.01


@pytest.mark.parametrize("method", ["feed", "sato", "toppra", "jerk-optimal"])
@pytest.mark.parametrize("name", sorted(TOOLPATH_MACHINES))
def test_golden(name, method, tmp_path, update_golden):
    machine = TOOLPATH_MACHINES[name]
    result = trajgen.convert(toolpath(name), machine and MACHINES / machine,
                             period=GOLDEN_PERIOD, retime=method, compensate="none",
                             allow_limit_exceed=True)
    out = result.write(tmp_path / f"{name}.csv")
    compare_golden(GOLDEN / f"{name}.{method}.csv", out.read_text(), update_golden, method)


def test_shipped_toolpaths_are_what_the_generator_makes():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_toolpaths",
                                                  TOOLPATHS / "make_toolpaths.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    for name, make in gen.PROGRAMS.items():
        assert (TOOLPATHS / name).read_text() == make(), f"{name}: regenerate the toolpaths"
