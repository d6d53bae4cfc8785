"""Kinematics speed: PMM and hexapod forward kinematics, vectorised Newton against a per-pose
loop with scipy.optimize.root, and inverse kinematics, in one run.

Run: ``python bench/bench_kinematics.py [n_poses] [--peer TREE]``. With ``--peer``, forward
kinematics of another source tree (for example the previous code, ``git worktree add
/tmp/base main``) is timed on the same poses in alternating subprocesses, and the ratio
printed. The poses follow a smooth trajectory sampled at 1 kHz; forward kinematics starts
every sample from the previous sample's solution (the true pose of the sample before) and
stops at max |length residual| <= 1e-10 mm, which keeps the poses within 1e-9 mm (also shown:
trajgen's default, 1e-11 mm). Targets (issue 16) on the 2-core machine when it is quiet:
forward >= 500,000 poses/s, inverse >= 5,000,000 poses/s; the machine is shared, so the
ratios against the peers measured in the same run are the figures
to compare between runs.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.optimize import root

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import best_of  # noqa: E402
from trajgen.machine import load_machine  # noqa: E402


def trajectory(kind: str, n: int) -> np.ndarray:
    t = np.arange(n) * 1e-3
    if kind == "hexapod":
        return np.column_stack([60 * np.sin(t), 40 * np.cos(0.7 * t), 800 + 50 * np.sin(0.3 * t),
                                np.radians(10) * np.sin(t), np.radians(8) * np.cos(0.4 * t),
                                np.radians(12) * np.sin(0.2 * t)])
    return np.column_stack([60 * np.sin(t), 40 * np.cos(0.7 * t), -1150 + 50 * np.sin(0.3 * t),
                            0.9 * t, np.radians(10) + np.radians(5) * np.sin(t)])


def loop_forward(k, lengths, guesses):
    """One scipy.optimize.root per pose, from the previous sample's pose, same tolerance."""
    out = np.empty_like(guesses)
    for i in range(lengths.shape[0]):
        sol = root(lambda x: k.inverse(x[None])[0] - lengths[i], guesses[i],
                   jac=lambda x: k.jacobian(x[None])[0], method="hybr", tol=1e-14)
        out[i] = sol.x
    return out


def main(n: int = 1_000_000, n_loop: int = 2000) -> None:
    print(f"{n:,} poses on a smooth 1 kHz trajectory; the loop peer on {n_loop:,} of them")
    for name in ("pmm", "hexapod"):
        k = load_machine(ROOT / "data" / "machines" / f"{name}.toml").kinematics
        P = trajectory(name, n)
        t_inv = best_of(lambda: k.inverse(P))
        L = k.inverse(P)
        previous = np.vstack([P[:1], P[:-1]])   # each sample from the previous sample's pose
        results = {}
        for tol in (1e-10, 1e-11):
            k.fk_tol = tol
            t_fwd = best_of(lambda: k.forward(L, guess=previous), repeat=2)
            err = np.abs(k.forward(L, guess=previous)[:, :3] - P[:, :3]).max()
            results[tol] = (t_fwd, err)
        k.fk_tol = 1e-11
        t_loop = best_of(lambda: loop_forward(k, L[:n_loop], previous[:n_loop]), repeat=1)
        loop_rate = n_loop / t_loop
        fwd_rate = n / results[1e-10][0]
        print(f"{name}:")
        print(f"  inverse            : {n / t_inv:14,.0f} poses/s   (target >= 5,000,000; "
              f"{n / t_inv / loop_rate:,.0f}x the forward loop)")
        for tol, (t_fwd, err) in results.items():
            print(f"  forward, tol {tol:.0e}: {n / t_fwd:14,.0f} poses/s   max position error "
                  f"{err:.1e} mm")
        print(f"  forward, loop      : {loop_rate:14,.0f} poses/s   (scipy.optimize.root per pose)")
        print(f"  forward speed-up   : {fwd_rate / loop_rate:14.0f}x  (forward target >= 500,000 "
              f"poses/s within 1e-9 mm)")


def robot(n: int = 20_000, n_loop: int = 500) -> None:
    """UR5 (example-robot-data) inverse kinematics along a smooth joint path: the batched
    solver against the same solver called once per sample (target >= 10,000 samples/s)."""
    try:
        k = load_machine(ROOT / "data" / "machines" / "ur5_robot.toml").kinematics
    except Exception as exc:  # noqa: BLE001 - example-robot-data missing
        print(f"robot: skipped ({exc})")
        return
    t = np.linspace(0, 1, n)[:, None]
    Q = k.home + 0.3 * np.sin(2 * np.pi * t * [1, 0.7, 0.5, 1.3, 0.9, 1.1])
    P = k.forward(Q)
    t_batch = best_of(lambda: k.inverse(P, guess=Q[0]), repeat=2)

    def loop():
        q = Q[:1]
        for i in range(n_loop):
            q = k.inverse(P[i:i + 1], guess=q)
    t_loop = best_of(loop, repeat=1)
    err = np.abs(k.forward(k.inverse(P, guess=Q[0])) - P).max()
    print(f"robot (UR5, 6 joints):\n  inverse, batched   : {n / t_batch:14,.0f} samples/s   "
          f"max pose error {err:.1e} (target >= 10,000)\n  inverse, per sample: "
          f"{n_loop / t_loop:14,.0f} samples/s   ({n / t_batch / (n_loop / t_loop):.0f}x)")


FORWARD_RATES = """
import sys, time
import numpy as np
from trajgen.machine import load_machine
{trajectory}
rates = []
for name in ("pmm", "hexapod"):
    k = load_machine({root!r} + "/data/machines/" + name + ".toml").kinematics
    P = trajectory(name, {n})
    L, previous = k.inverse(P), np.vstack([P[:1], P[:-1]])
    k.fk_tol = 1e-10
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        k.forward(L, guess=previous)
        best = min(best, time.perf_counter() - t0)
    rates.append({n} / best)
import kinematics
assert kinematics.__file__.startswith({root!r}), kinematics.__file__
print(*rates)
"""


def forward_rates(tree: Path, n: int) -> np.ndarray:
    """Forward poses/s of the PMM and the hexapod (tol 1e-10 mm) with the code of ``tree``."""
    import inspect
    import os
    import subprocess
    code = FORWARD_RATES.format(trajectory=inspect.getsource(trajectory), root=str(tree), n=n)
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True, env={**os.environ, "PYTHONPATH": str(tree)}).stdout
    return np.array(out.split(), dtype=float)


def against_peer(peer: Path, n: int, rounds: int = 3) -> None:
    """This tree's forward kinematics against ``peer``'s, alternating, best of each."""
    ours, theirs = np.zeros(2), np.zeros(2)
    for _ in range(rounds):
        theirs = np.maximum(theirs, forward_rates(peer, n))
        ours = np.maximum(ours, forward_rates(ROOT, n))
    print(f"forward against {peer} ({rounds} alternating rounds, best of each, tol 1e-10):")
    for i, name in enumerate(("pmm", "hexapod")):
        print(f"  {name:8s}: {ours[i]:12,.0f} poses/s against {theirs[i]:12,.0f}   "
              f"({ours[i] / theirs[i]:.2f}x)")


if __name__ == "__main__":
    args = sys.argv[1:]
    peer = None
    if "--peer" in args:
        at = args.index("--peer")
        peer = Path(args[at + 1]).resolve()
        del args[at:at + 2]
    n_poses = int(args[0]) if args else 1_000_000
    if peer is not None:
        against_peer(peer, n_poses)
    main(n_poses)
    robot()
