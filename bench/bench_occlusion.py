"""Benchmark of the occlusion space C6 (paper subsection "Occlusion Space", verification case:
f1, beta_y = 15 deg, kappa1 icosahedron edge 14 at (-67.5, 0, 240), COMET camera s1).

Times, in one run: C3 (the reference: build + vertices + volume), the exact C6 holes, the C6
volume with manifold3d, the exact C6 end to end, the paper's ray-grid method at 0.5 deg, and
the ray-casting ground truth for 10^4 poses. Each figure is given as a ratio against C3
measured in the same run (this machine is noisy). Paper: ray casting 0.7 s, C6 1.32 s.

``--many-holes`` adds the many-holes case: the space of the machined scene's deepest pocket
feature (p4_floor) seen at a 25 deg tilt, valid for an orientation set of 27 orientations
(+-5 deg per axis about it, step 5; a set, not a certified range, so every distinct projector
offset gets its own shadows) so that camera and projector shadows give about 10^4 convex holes; times building
the hole index, sampling 1 000 poses (target 1 s) and the same membership test by the plain
loop over the holes on 2 000 points (the reference for the index), in one run.

    python bench/bench_occlusion.py [--repeat 20] [--many-holes]
"""
from __future__ import annotations

import argparse

import numpy as np

from cspace_gym import Feature, comet_pro_ae, world_rotations
from cspace_gym.bodies import icosahedron_mesh, make_body
from cspace_gym.spaces import c3_space
from cspace_gym.spaces.occlusion import c6_space, line_of_sight_clear, occlusion_holes
from cspace_gym.transforms import pose
from timing import median_cpu_time, median_time, reference_workload  # noqa: E402

PAPER_C6_S = 1.32
TARGET_S = 0.050


def many_holes() -> dict:
    """Sampling from a space with >= 10^4 holes (see the module doc)."""
    import time

    from cspace_gym.integrate import integrate
    from cspace_gym.orientation import OrientationRange
    from cspace_gym.scene import load_scene

    ref = median_time(reference_workload, 5)
    print(f"reference workload: {ref * 1e3:.1f} ms (CPU time {median_cpu_time(reference_workload, 5) * 1e3:.1f} ms)")
    scene = load_scene("machined")
    f = scene.feature("p4_floor")
    box = OrientationRange(np.array([-5.0, 20.0, -5.0]), np.array([5.0, 30.0, 5.0]))
    R = world_rotations(f.rotation, box.grid(5.0))
    t = time.perf_counter()
    res = integrate(scene.sensor, [f], R, bodies=[scene.object_body, *scene.occluders], volumes=False)
    t_int = time.perf_counter() - t
    space = res.space()
    fresh = type(space)(space.convex, space.rotations, space.frame, space.label, space.holes, space.regions)
    t, c = time.perf_counter(), time.process_time()
    fresh.sample(1, np.random.default_rng(0))          # builds the index once
    t_index = time.perf_counter() - t
    t = time.perf_counter()
    fresh.sample_poses(1000, np.random.default_rng(1))
    t_sample = time.perf_counter() - t
    cpu = time.process_time() - c
    P = space.convex.sample(2000, np.random.default_rng(2))
    t = time.perf_counter()
    a = fresh.contains(P)
    t_idx = time.perf_counter() - t
    t = time.perf_counter()
    b = space.convex.contains(P)
    for h in space.holes:
        b &= ~h.contains(P)
    t_loop = time.perf_counter() - t
    assert np.array_equal(a, b)
    n = len(space.holes)
    # the same on 10^4 small random convex holes (hulls of 8 points, sd 1.5 mm) in a 100 mm cube
    from cspace_gym.cspace import CSpace
    from cspace_gym.polytope import Polytope

    rng = np.random.default_rng(0)
    small = [Polytope.from_points(c + rng.normal(size=(8, 3)) * 1.5) for c in rng.uniform(0, 100, (10_000, 3))]
    cube = CSpace(Polytope.box([0, 0, 0], [100, 100, 100]), np.eye(3)[None], holes=small)
    t = time.perf_counter()
    cube.sample(1, np.random.default_rng(0))
    t_small_index = time.perf_counter() - t
    t = time.perf_counter()
    cube.sample_poses(1000, np.random.default_rng(1))
    t_small = time.perf_counter() - t
    print(f"10^4 small random holes: index build {t_small_index:.2f} s, sampling 1000 poses {t_small:.3f} s "
          f"(together {(t_small_index + t_small) / ref:.1f}x reference) "
          f"(target 1 s with the build: {'met' if t_small_index + t_small <= 1.0 else 'MISSED'})")
    print(f"many holes: {n} holes (integration {t_int:.1f} s); index build {t_index:.2f} s; sampling 1000 poses "
          f"{t_sample:.3f} s (+ build {t_index + t_sample:.2f} s = {(t_index + t_sample) / ref:.1f}x reference; target 1 s: "
          f"{'met' if t_index + t_sample <= 1.0 else 'MISSED'}; CPU time of both {cpu:.2f} s); contains on 2000 points: index {t_idx * 1e3:.1f} ms, "
          f"plain loop {t_loop * 1e3:.0f} ms ({t_loop / max(t_idx, 1e-9):.0f}x)")
    return {"reference_s": ref, "holes": n, "index_s": t_index, "sample_s": t_sample, "contains_index_s": t_idx, "loop_s": t_loop}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--many-holes", action="store_true", help="only the >= 10^4-hole sampling case")
    args = ap.parse_args(argv)
    if args.many_holes:
        return many_holes()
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
