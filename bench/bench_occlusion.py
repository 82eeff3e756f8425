"""Benchmark of the occlusion space C6 (paper subsection "Occlusion Space", verification case:
f1, beta_y = 15 deg, kappa1 icosahedron edge 14 at (-67.5, 0, 240), COMET camera s1).

Times, in one run: C3 (the reference: build + vertices + volume), the exact C6 holes, the C6
volume with manifold3d, the exact C6 end to end, the paper's ray-grid method at 0.5 deg, and
the ray-casting ground truth for 10^4 poses. Each figure is given as a ratio against C3
measured in the same run (this machine is noisy). Paper: ray casting 0.7 s, C6 1.32 s.

    python bench/bench_occlusion.py [--repeat 20]
"""
from __future__ import annotations

import argparse

import numpy as np

from cspace_gym import Feature, comet_pro_ae, world_rotations
from cspace_gym.bodies import icosahedron_mesh, make_body
from cspace_gym.spaces import c3_space
from cspace_gym.spaces.occlusion import c6_space, line_of_sight_clear, occlusion_holes
from cspace_gym.transforms import pose
from timing import median_time  # noqa: E402

PAPER_C6_S = 1.32
TARGET_S = 0.050




def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args(argv)
    s1 = comet_pro_ae(projector=False)
    f1 = Feature.from_euler("f1", [0, 0, 0], length=50.0)
    R = world_rotations(f1.rotation, [[0, 15, 0]])
    mesh = icosahedron_mesh(14.0)

    def body():
        return make_body("kappa1", mesh).transformed(pose([-67.5, 0, 240]))

    def c3_ready():
        c3 = c3_space(s1, f1, R)
        c3.convex.vertices                     # qhull once, as any user of C3 does
        return c3

    k1 = body()
    c3 = c3_ready()
    k1.piece_polytopes, k1.intersector         # warm caches of the body (built once per scene)

    rows = []

    def row(name, fn, repeat=args.repeat):
        t = median_time(fn, repeat)
        rows.append((name, t))
        return t

    ref = row("C3 exact + vertices + volume (reference)", lambda: c3_space(s1, f1, R).volume)
    row("body kappa1: make_body + transformed", body)
    pre = [c3_ready() for _ in range(args.repeat)]
    it = iter(pre)
    t_holes = row("C6 exact: holes (5 shadows)", lambda: occlusion_holes(next(it), s1, [f1], [k1]))
    c6s = [c6_space(c3_ready(), s1, [f1], [k1]) for _ in range(args.repeat)]
    it2 = iter(c6s)
    t_vol = row("C6 exact: volume (manifold3d Boolean)", lambda: next(it2).volume)
    t_all = row("C6 exact end to end (C3 + holes + volume)",
                lambda: c6_space(c3_space(s1, f1, R), s1, [f1], [k1]).volume)
    info = {}
    t_paper = row("C6 paper method, 0.5 deg rays (holes)",
                  lambda: occlusion_holes(c3, s1, [f1], [k1], method="paper", ray_step_deg=0.5, info=info),
                  repeat=max(3, args.repeat // 4))
    t_paper_vol = row("C6 paper method, 0.5 deg, end to end (+ volume)",
                      lambda: c6_space(c3_space(s1, f1, R), s1, [f1], [k1], method="paper").volume,
                      repeat=max(3, args.repeat // 4))
    p = c3.convex.sample(10_000, np.random.default_rng(0))
    poses = c3.poses(p)
    t_gt = row("ground truth: ray casting 10^4 poses x 5 points",
               lambda: line_of_sight_clear(s1, [f1], poses, [k1]), repeat=max(3, args.repeat // 4))

    print(f"{'case':52s} {'median ms':>10s} {'x C3':>8s}")
    for name, t in rows:
        print(f"{name:52s} {t * 1e3:10.3f} {t / ref:8.2f}")
    print(f"paper rays per run: {info['rays']}, hits {info['hits']}, backend {info['ray_backend']}")
    print(f"ground truth throughput: {5 * len(p) / t_gt / 1e6:.2f} M segments/s")
    print(f"exact C6 holes {t_holes * 1e3:.2f} ms, + volume {t_vol * 1e3:.2f} ms; end to end "
          f"{t_all * 1e3:.2f} ms vs target {TARGET_S * 1e3:.0f} ms "
          f"({'met' if t_all <= TARGET_S else 'MISSED'}); paper reported {PAPER_C6_S} s "
          f"-> speed-up {PAPER_C6_S / t_all:.0f}x (different machine)")
    print(f"paper method here: {t_paper_vol * 1e3:.1f} ms end to end, {t_paper / t_holes:.1f}x the exact holes")
    return {"rows": rows, "reference_s": ref}


if __name__ == "__main__":
    main()
