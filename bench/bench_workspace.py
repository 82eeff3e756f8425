"""Membership speed of the C8 regions (points/s), with a ratio against a plain numpy
distance computation on the same points timed in the same run.

    python bench/bench_workspace.py
"""
import time

import numpy as np

from cspace_gym.robot import RobotModel
from cspace_gym.spaces.workspace import KinematicRegion, ShellRegion
from cspace_gym.transforms import euler_zyx, pose


def rate(fn, P, repeat=5):
    fn(P[:1000])
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn(P)
        ts.append(time.perf_counter() - t)
    return len(P) / float(np.median(ts))


def main():
    P = np.random.default_rng(6).uniform(-2000, 2000, (200_000, 3))
    ref = rate(lambda X: np.linalg.norm(X, axis=1) < 1500, P)
    R = euler_zyx([0, 180, 0])
    kin = KinematicRegion.from_robot(RobotModel(mount=pose([0, 0, 250]), workspace=("kinematic",)), R)
    shell = ShellRegion(1000, 1800)
    print(f"reference (numpy norm): {ref:,.0f} points/s")
    for name, reg in (("kinematic region", kin), ("shell region", shell)):
        r = rate(reg.contains, P)
        print(f"{name:18s} {r:,.0f} points/s  ({r / ref:.3f} x reference)")


if __name__ == "__main__":
    main()
