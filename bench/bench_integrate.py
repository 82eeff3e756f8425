"""Benchmark of the integration strategy (issue: occlusion, multisensor, workspace).

In one run: the academic case (4 devices, 3 features, 2 occluders, shell workspace, all
features at once) -- all C-spaces for all 4 devices' positioning frames -- and the paper's C6
case (comet scene: occlusion space of f1 by kappa1); medians, with ratios against a fixed
numpy workload timed in the same run (this machine is noisy).

    python bench/bench_integrate.py [--repeat 10]
"""
from __future__ import annotations

import argparse

import numpy as np

from cspace_gym.integrate import integrate_scene
from cspace_gym.scene import load_scene
from timing import median_time, reference_workload  # noqa: E402






def academic_all_devices(scene):
    res = integrate_scene(scene, volumes=False)
    return [res.space(d) for d in scene.sensor.device_names]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=10)
    args = ap.parse_args(argv)
    academic, comet = load_scene("academic"), load_scene("comet")
    ref = median_time(reference_workload, 5)
    rows = [
        ("academic: joint C-spaces of s1..s4 (no volumes)", median_time(lambda: academic_all_devices(academic), args.repeat)),
        ("academic: the same + volume of the s1 space", median_time(lambda: integrate_scene(academic, volumes=False).space().volume, args.repeat)),
        ("comet (paper C6 case): joint space incl. occlusion", median_time(lambda: integrate_scene(comet, volumes=False), args.repeat)),
    ]
    res = integrate_scene(comet, volumes=False)
    c6 = [s for s in res.steps if s.constraint == "C6"][0]
    occl = []
    for _ in range(args.repeat):
        occl.append(next(s for s in integrate_scene(comet, volumes=False).steps if s.constraint == "C6").seconds)
    rows.append(("comet: occlusion step C6 alone (holes, both devices)", float(np.median(occl))))
    print(f"reference workload: {ref * 1e3:.1f} ms")
    print(f"{'case':55s} {'median ms':>10s} {'x reference':>12s}")
    for name, t in rows:
        print(f"{name:55s} {t * 1e3:10.1f} {t / ref:12.3f}")
    print(integrate_scene(academic).table())
    return rows, c6


if __name__ == "__main__":
    main()
