"""Robustness over random scenes (hypothesis): every scene computes without an exception (an
empty space is a result), and samples of every non-empty joint C-space pass the pointwise
check, occlusion included. Degenerate geometry is handled on purpose. The second strategy
adds certified orientation ranges, sensors with two or three devices and non-convex
occluders with many convex pieces (coacd) or triangle shadows, and checks samples at
orientations drawn from the whole range."""
import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from cspace_gym import Feature, Frustum, ImagingDevice, Sensor, check_viewpoint, world_rotations
from cspace_gym.bodies import box_mesh, icosahedron_mesh, make_body, octahedron_mesh
from cspace_gym.budget import BudgetExceeded
from cspace_gym.integrate import integrate
from cspace_gym.orientation import OrientationRange
from cspace_gym.polytope import Polytope
from cspace_gym.transforms import pose


def _bracket():
    parts = [trimesh.creation.box([60, 10, 40]).apply_translation([0, -25, 0]),
             trimesh.creation.box([60, 10, 40]).apply_translation([0, 25, 0]),
             trimesh.creation.box([60, 60, 10]).apply_translation([0, 0, 25])]
    return make_body("bracket", trimesh.boolean.union(parts, engine="manifold"))


def _poses(rotations, positions):
    """(r * n, 4, 4) poses: every rotation (r, 3, 3) at every position (n, 3), one batch for
    the pointwise check (one call instead of one per rotation)."""
    R, P = np.asarray(rotations).reshape(-1, 3, 3), np.asarray(positions).reshape(-1, 3)
    T = np.broadcast_to(np.eye(4), (len(R), len(P), 4, 4)).copy()
    T[:, :, :3, :3] = R[:, None]
    T[:, :, :3, 3] = P[None]
    return T.reshape(-1, 4, 4)


@pytest.fixture(scope="module")
def pool():
    """Occluders, convex and non-convex; coacd runs once here, hypothesis moves them."""
    return [make_body("ico", icosahedron_mesh(30.0)), make_body("octa", octahedron_mesh(40.0)),
            make_body("box", box_mesh([50, 20, 30])), _bracket()]


@st.composite
def scenes(draw):
    fx = draw(st.floats(30, 80))
    fy = draw(st.floats(20, fx))
    near = draw(st.floats(150, 500))
    far = near + draw(st.floats(100, 700))
    devs = [ImagingDevice("cam", Frustum.from_fov(fx, fy, near, far))]
    tf = {}
    if draw(st.booleans()):
        devs.append(ImagingDevice("proj", Frustum.from_fov(fx + 10, fy + 5, near * 0.6, far * 1.2),
                                  depth_limits=(near * 0.8, None) if draw(st.booleans()) else None))
        tf["proj"] = pose([draw(st.floats(50, 250)), 0, 0], [0, -draw(st.floats(0, 25)), 0])
    err = draw(st.one_of(st.none(), st.tuples(*[st.floats(0, 15)] * 3)))
    sensor = Sensor(devs, tf, tcp=(0, 0, (near + far) / 2), kinematic_error=err)
    n_feat = draw(st.integers(1, 3))
    feats = []
    for i in range(n_feat):
        xyz = [draw(st.floats(-80, 80)), draw(st.floats(-80, 80)), 0.0]
        kind = draw(st.sampled_from(["planar", "planar", "concave", "convex"]))
        height = 0.0 if kind == "planar" else draw(st.floats(1, 30))
        feats.append(Feature.from_euler(f"f{i}", xyz, [draw(st.floats(-30, 30)), draw(st.floats(-15, 15)), 0],
                                        length=draw(st.floats(0, 40)), height=height, kind=kind))
    n_rot = draw(st.integers(1, 3))
    eulers = [[draw(st.floats(-180, 180)), draw(st.floats(-20, 20)), draw(st.floats(-20, 20))] for _ in range(n_rot)]
    occ = [(draw(st.integers(0, 3)), [draw(st.floats(-150, 150)), draw(st.floats(-150, 150)),
                                      draw(st.floats(60, far))], draw(st.floats(-90, 90)))
           for _ in range(draw(st.sampled_from([2, 3, 1, 0])))]
    return sensor, feats, eulers, occ


@settings(max_examples=200, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(scenes())
def test_random_scenes_compute_and_samples_pass(pool, scene):
    sensor, feats, eulers, occ = scene
    bodies = [pool[i].transformed(pose(xyz, [yaw, 0, 0])) for i, xyz, yaw in occ]
    R = world_rotations(np.eye(3), eulers)
    res = integrate(sensor, feats, R, bodies=bodies, volumes=False)
    event(f"emptied by {res.emptied_by}" if res.is_empty else f"non-empty, {len(bodies)} bodies")
    if res.is_empty:
        assert res.emptied_by in {s.constraint for s in res.steps}
        return
    space = res.space()
    share = space.volume / space.convex.volume
    event("residual below 1e-4 of its convex part" if share < 1e-4 else "sampled")
    if share < 1e-4:  # a sliver left by the occlusion holes: sampling it needs > 10^6 candidates
        return
    # the mesh volume and the membership test describe the same set
    cand = space.convex.sample(20_000, np.random.default_rng(1))
    est = space.contains(cand).mean()
    assert abs(est - share) < 5 * np.sqrt(share * max(0.0, 1 - share) / len(cand)) + 1e-4, (est, share)
    P = space.sample(100, np.random.default_rng(0))
    # a hole boundary is a grazing line of sight: ray casting is ill-posed within 1e-3 mm of it
    far_from_holes = np.ones(len(P), bool)
    for h in space.holes:
        far_from_holes &= np.abs(h.slack(P)) > 1e-3
    P = P[far_from_holes]
    chk = check_viewpoint(sensor, feats, _poses(space.rotations, P), kinematic_error=sensor.kinematic_error,
                          bodies=bodies)
    assert chk.ok.all(), {k: int((v < 0).sum()) for k, v in chk.margins.items()}


def test_degenerate_polytopes_are_handled():
    # sliver: a box 1e-9 mm thin is treated as empty, not a qhull crash
    assert Polytope.box([0, 0, 0], [1, 1, 1e-9]).is_empty
    # coplanar cluster -> clear error
    with pytest.raises(ValueError, match="span no volume"):
        Polytope.from_points(np.random.default_rng(0).uniform(size=(50, 2)) @ np.eye(2, 3))
    # a thin but valid polytope still gives vertices and a volume
    thin = Polytope.box([0, 0, 0], [1, 1, 1e-4])
    assert thin.volume == pytest.approx(1e-4, rel=1e-6)


def test_inverted_mesh_is_rejected():
    m = trimesh.creation.box([10, 10, 10])
    m.invert()
    with pytest.raises(ValueError, match="body inv"):
        make_body("inv", m)


def test_degenerate_convex_feature_gets_no_solid():
    from cspace_gym.bodies import feature_body

    thin = Feature.from_euler("f", [0, 0, 0], length=5.96e-8, height=1.0, kind="convex")
    assert feature_body(thin) is None
    cube = Feature.from_euler("c", [0, 0, 0], length=40, height=40, kind="convex")
    assert feature_body(cube).mesh.volume == pytest.approx(64000)
    assert feature_body(cube).mesh.bounds[0, 2] == pytest.approx(0.0)


# ---------------------------------------------------------------------------- ranges, devices, pieces
def _comb():
    """A non-convex fixture with many convex pieces: a bar with five teeth (coacd)."""
    parts = [trimesh.creation.box([100, 12, 10])]
    parts += [trimesh.creation.box([8, 12, 30]).apply_translation([x, 0, 20]) for x in (-44, -22, 0, 22, 44)]
    return make_body("comb", trimesh.boolean.union(parts, engine="manifold"))


def _pocketed_block():
    """A block with two cylindrical pockets, occluding through its triangles (no pieces)."""
    import manifold3d

    block = manifold3d.Manifold.cube((80, 50, 30), True)
    cut = [manifold3d.Manifold.cylinder(40, r, r, 48).translate((x, 0, -5)) for x, r in ((-20, 12), (20, 9))]
    m = manifold3d.Manifold.batch_boolean([block] + cut, manifold3d.OpType.Subtract).to_mesh()
    mesh = trimesh.Trimesh(np.asarray(m.vert_properties)[:, :3], np.asarray(m.tri_verts), process=False)
    return make_body("pocketed", mesh, decomposition="triangles")


@pytest.fixture(scope="module")
def pieces_pool():
    comb, block = _comb(), _pocketed_block()
    assert len(comb.pieces) >= 4 and block.info["decomposition"] == "triangles"
    return [comb, block, _bracket(), make_body("ico", icosahedron_mesh(30.0))]


@st.composite
def ranged_scenes(draw):
    """Multi-device sensors, an orientation range certified on a grid, non-convex occluders
    with many convex pieces or triangle shadows."""
    fx = draw(st.floats(35, 70))
    near = draw(st.floats(200, 450))
    far = near + draw(st.floats(150, 500))
    devs = [ImagingDevice("cam", Frustum.from_fov(fx, fx * 0.7, near, far))]
    tf = {}
    for k in range(draw(st.integers(1, 2))):
        devs.append(ImagingDevice(f"proj{k}", Frustum.from_fov(fx + 15, fx * 0.7 + 10, near * 0.5, far * 1.3)))
        tf[f"proj{k}"] = pose([draw(st.floats(-150, 150)), draw(st.floats(-60, 60)), 0],
                              [0, draw(st.floats(-20, 20)), draw(st.floats(-10, 10))])
    err = draw(st.one_of(st.none(), st.tuples(*[st.floats(0, 5)] * 3)))
    sensor = Sensor(devs, tf, tcp=(0, 0, (near + far) / 2), kinematic_error=err)
    feat = Feature.from_euler("f", [draw(st.floats(-30, 30)), draw(st.floats(-30, 30)), 0.0],
                              [draw(st.floats(-30, 30)), draw(st.floats(-10, 10)), 0],
                              length=draw(st.floats(0, 30)))
    half = [draw(st.sampled_from([0.0, 1.0, 2.0, 3.0])) for _ in range(3)]
    box = OrientationRange(-np.array(half), np.array(half))
    step = draw(st.sampled_from([2.0, 3.0]))
    occ = [(draw(st.integers(0, 3)), [draw(st.floats(-120, 120)), draw(st.floats(-120, 120)),
                                      draw(st.floats(50, near))], draw(st.floats(-90, 90)))
           for _ in range(draw(st.integers(1, 2)))]
    return sensor, feat, box, step, occ


@settings(max_examples=100, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(ranged_scenes())
def test_certified_ranges_with_devices_and_pieces_pass_everywhere(pieces_pool, scene):
    """Samples of every non-empty certified space pass the pointwise check (frustum, depth,
    kinematic error) and ray casting (every device, every body) for orientations drawn from
    the whole range, not only its grid nodes."""
    sensor, feat, box, step, occ = scene
    bodies = [pieces_pool[i].transformed(pose(xyz, [yaw, 0, 0])) for i, xyz, yaw in occ]
    R = world_rotations(feat.rotation, box.grid(step))
    res = integrate(sensor, [feat], R, bodies=bodies, certify=(box, step), volumes=False)
    event(f"emptied by {res.emptied_by}" if res.is_empty else
          f"non-empty, {len(sensor.devices)} devices, bodies {sorted(b.name for b in bodies)}")
    if res.is_empty:
        return
    space = res.space()
    try:
        P = space.sample(40, np.random.default_rng(0), max_tries=400_000)
    except BudgetExceeded:
        event("residual too thin to sample within 4e5 candidates")
        return
    far_from_holes = np.ones(len(P), bool)       # grazing lines of sight: ray casting is ill-posed
    for h in space.holes:
        far_from_holes &= np.abs(h.slack(P)) > 1e-3
    P = P[far_from_holes]
    eulers = np.vstack([box.sample(12, np.random.default_rng(1)), box.lo, box.hi])
    chk = check_viewpoint(sensor, [feat], _poses(world_rotations(feat.rotation, eulers), P),
                          kinematic_error=sensor.kinematic_error, bodies=bodies)
    assert chk.ok.all(), {k: int((v < 0).sum()) for k, v in chk.margins.items()}
