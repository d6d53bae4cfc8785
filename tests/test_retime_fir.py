"""jerk-fir: every axis's v, a and j kept at the servo period (checked by differences), close
to TOPP-RA's velocity/acceleration-only time on a blended CAM polyline."""

from __future__ import annotations

import numpy as np

import trajgen
from trajgen.retime.core import check_limits

from conftest import MACHINES

VMC = MACHINES / "vmc_xyc.toml"


def cam_program(n=400):
    th = np.linspace(0.0, 4 * np.pi, n)
    r = 40 + 8 * np.sin(3 * th)
    body = "\n".join(f"X{x:.4f} Y{y:.4f} Z{0.5 * np.sin(t):.4f}"
                     for x, y, t in zip(r * np.cos(th), r * np.sin(th), th))
    return "G21 G90 G0 X40 Y0 Z5\nG1 Z0 F1000\nF4000\n" + body + "\nG1 X0 Y0\nG0 Z5\nM2"


def test_every_axis_keeps_v_a_j_and_the_time_is_close_to_toppra():
    text = cam_program()
    fir = trajgen.convert(text, VMC, retime="jerk-fir")
    top = trajgen.convert(text, VMC, retime="toppra", allow_limit_exceed=True)  # checks v, a itself
    v, a, j = fir.machine.limit_arrays()
    assert check_limits(fir.trajectory.values, 1e-3, v, a, j) is None
    # TOPP-RA (v, a only) is a lower bound; jerk-fir within 12 % of it here (1.104 measured:
    # the moving average spreads the slow plunge feed over 0.1 s of motion)
    assert top.summary["duration_s"] <= fir.summary["duration_s"]
    assert fir.summary["duration_s"] <= 1.12 * top.summary["duration_s"]
    # and the tool stays on the (blended) path: the same end point
    end = fir.machine.kinematics.forward(fir.trajectory.values[-1:])
    assert np.allclose(end[0, :3], [0.0, 0.0, 5.0], atol=1e-9)


def test_a_rotary_program_keeps_the_limits_of_c():
    text = "G21 G90 G0 X10 Y0 C0\nG1 X20 C90 F3000\nX30 C45\nY10 C180\nM2"
    r = trajgen.convert(text, VMC, retime="jerk-fir")
    v, a, j = r.machine.limit_arrays()
    assert check_limits(r.trajectory.values, 1e-3, v, a, j) is None


def test_drilling_feed_moves_next_to_rapids_keep_the_jerk_limit():
    """Straight feed moves (Ruckig, time-optimal) between rapids: every junction of two
    motions is held at rest for two periods, so no difference adds the ends of both."""
    holes = "\n".join(f"G0 X{10 * k} Y0\nG1 Z-2 F3000\nG0 Z5" for k in range(6))
    text = "G21 G90 G0 X0 Y0 Z5\n" + holes + "\nM2"
    for method in ("jerk-fir", "toppra"):
        r = trajgen.convert(text, VMC, retime=method, allow_limit_exceed=True)
        v, a, j = r.machine.limit_arrays()
        orders = (1, 2, 3) if method == "jerk-fir" else (1, 2)
        assert check_limits(r.trajectory.values, 1e-3, v, a, j, orders=orders) is None, method
