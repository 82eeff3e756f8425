"""C2 (paper Eq. CV2): orientation sets with both engines, the paper's discretisation figures,
and the certified continuous orientation range."""
import numpy as np
import pytest

from cspace_gym import OrientationRange, check_viewpoint, device_poses, euler_grid, world_rotations
from cspace_gym.spaces import c2_certified, c2_space
from cspace_gym.spaces.orientation_space import C2_ENGINES, c2_sampled
from cspace_gym.transforms import make_transform


def paper_grid(step):
    """gamma_x, beta_y in [-5, 5] with ``step``; alpha_z in {-10, 0, 10} (paper C2 case)."""
    return euler_grid([-10, -5, -5], [10, 5, 5], [10, step, step])


@pytest.mark.parametrize("step,count", [(5, 27), (2.5, 75)])
def test_engines_agree(s1, f0, step, count):
    R = world_rotations(f0.rotation, paper_grid(step))
    assert len(R) == count
    vols = {name: c2_space(s1, f0.position, R, engine=name).volume for name in C2_ENGINES}
    ref = vols["manifold"]
    for name, v in vols.items():
        assert v == pytest.approx(ref, rel=1e-6), name


def test_engines_agree_on_membership(s1, f1, rng):
    R = world_rotations(f1.rotation, paper_grid(5))
    a = c2_space(s1, f1.surface_points, R, engine="halfspace")
    b = c2_space(s1, f1.surface_points, R, engine="manifold")
    pts = a.convex.sample(5000, rng)
    far = np.abs(b.convex.slack(pts)) > 1e-4
    assert np.array_equal(a.contains(pts[far]), b.contains(pts[far]))


#: Measured C2 volumes (mm^3) of the paper case (f0, s1 datasheet frustum, lens frame), and the
#: ratios they give. Wrong grids measured for comparison: alpha_z dropped 47 590 377 /
#: 47 565 151 / 47 558 097 (ratios 0.999852, 0.999322); alpha and gamma ranges swapped
#: 25 703 299 / 25 695 130 / 25 692 821 (ratios 0.999910, 0.999592).
PAPER_C2_VOLUMES = {5: 41_076_558.697, 2.5: 41_062_956.084, 1: 41_059_178.270}


def test_paper_discretisation_ratios(s1, f0):
    """Paper: Vol(1 deg)/Vol(2.5 deg) = 0.9999 and Vol(1 deg)/Vol(5 deg) = 0.9995 (f0, s1, lens).
    Here 0.999908 and 0.999577. The volumes themselves are asserted (1e-8 relative: an exact
    qhull volume) and the ratios at 1e-6, so a grid without alpha_z or with the alpha and gamma
    ranges swapped fails (their values above)."""
    vol = {st: c2_space(s1, f0.position, world_rotations(f0.rotation, paper_grid(st))).volume
           for st in (5, 2.5, 1)}
    for st, v in PAPER_C2_VOLUMES.items():
        assert vol[st] == pytest.approx(v, rel=1e-8), st
    assert vol[1] / vol[2.5] == pytest.approx(0.999908, abs=1e-6)
    assert vol[1] / vol[5] == pytest.approx(0.999577, abs=1e-6)
    assert vol[1] / vol[2.5] == pytest.approx(0.9999, abs=1e-4)   # the paper's figures
    assert vol[1] / vol[5] == pytest.approx(0.9995, abs=1e-4)
    assert vol[1] < vol[2.5] < vol[5]  # finer sets are more restrictive (Eq. CV2_inequality)


def test_paper_c2_grid_is_the_papers(s1, f0):
    """The grid itself: alpha_z in {-10, 0, 10}, beta_y and gamma_x in [-5, 5] (27 at 5 deg)."""
    g = paper_grid(5)
    assert len(g) == 27
    assert set(np.round(g[:, 0], 9)) == {-10.0, 0.0, 10.0}
    assert set(np.round(g[:, 1], 9)) == set(np.round(g[:, 2], 9)) == {-5.0, 0.0, 5.0}


def test_unknown_engine(s1, f0):
    with pytest.raises(ValueError, match="unknown engine"):
        c2_space(s1, f0.position, np.eye(3)[None], engine="magic")


def _all_valid(sensor, feature, positions, R_P, *, frame=None, device=None, kinematic_error=None,
               accuracy=True, chunk=500):
    """Smallest margin of the pointwise check (frustum, depth limits, kinematic error) over
    every (position, rotation) pair; the same steps as ``check_viewpoint`` (device poses,
    points in the device frame y = (g - o) R_d, frustum halfspaces; the test below ties the two),
    with the position's term split off so that pairs cost one product per face."""
    device = sensor.reference if device is None else device
    dev = sensor.device(device)
    A, b = dev.frustum.halfspaces
    A2, b2 = dev.accuracy_halfspaces()
    if accuracy and len(A2):
        A, b = np.vstack([A, A2]), np.concatenate([b, b2])
    support = 0.0
    if kinematic_error is not None:
        R_ref_d = sensor.device_in_reference(device)[:3, :3]
        support = np.abs(A @ R_ref_d.T) @ np.asarray(kinematic_error, float)
    G, P = feature.surface_points, np.asarray(positions, float)
    T = device_poses(sensor, make_transform(R_P, np.zeros((len(R_P), 3))), frame, device)  # origin p + off
    worst = np.inf
    for s in range(0, len(R_P), chunk):
        R_d, off = T[s:s + chunk, :3, :3], T[s:s + chunk, :3, 3]
        RA = R_d @ A.T                                                     # (m, 3, f)
        # a . y = a . ((g - off) R_d) - a . (p R_d), y the point in the device frame
        ga = np.einsum("ki,mif->mkf", G, RA) - np.einsum("mi,mif->mf", off, RA)[:, None]
        pa = np.einsum("ni,mif->mnf", P, RA)
        worst = min(worst, float((b - support - ga.max(axis=1)[:, None] + pa).min()))
    return worst


def test_all_valid_matches_the_pointwise_check(comet, f1, rng):
    """The batched helper gives the pointwise check's margins (both frames, both devices)."""
    box = OrientationRange(np.array([-10.0, -5.0, -5.0]), np.array([10.0, 5.0, 5.0]))
    R = world_rotations(f1.rotation, box.sample(7, rng))
    for frame in (None, "tcp"):
        p = c2_space(comet, f1.surface_points, R[:1], frame=frame).sample(5, rng)
        for dev in comet.device_names:
            err = comet.kinematic_error
            for i in range(len(p)):
                T = make_transform(R, np.broadcast_to(p[i], (len(R), 3)))
                ref = check_viewpoint(comet, f1, T, frame=frame, devices=[dev], incidence=False,
                                      kinematic_error=err).margin.min()
                assert _all_valid(comet, f1, p[i:i + 1], R, frame=frame, device=dev,
                                  kinematic_error=err) == pytest.approx(ref, abs=1e-9)


def test_certified_range_holds_for_every_orientation_inside(s1, f1, rng):
    """10^4 random orientations of the range: every sampled position (and every extreme
    viewpoint) of the certified space passes the pointwise check for each of them."""
    rng_box = OrientationRange(np.array([-10.0, -5.0, -5.0]), np.array([10.0, 5.0, 5.0]))
    space = c2_certified(s1, f1.surface_points, f1.rotation, rng_box, step=2.5)
    assert not space.is_empty
    eulers = rng_box.sample(10_000, rng)
    R = world_rotations(f1.rotation, eulers)
    positions = np.vstack([space.vertices, space.sample(40, rng)])
    assert _all_valid(s1, f1, positions, R) >= 0.0
    # the margin is thin: the worst extreme viewpoint is within a millimetre of failing
    assert _all_valid(s1, f1, space.vertices, R) < 1.0


def test_grid_only_space_fails_between_its_orientations(s1, f1, rng):
    """The paper's warning, measured: the plain (uncertified) C2 of a coarse set has extreme
    viewpoints that fail for orientations between the set's members."""
    rng_box = OrientationRange(np.array([-10.0, -5.0, -5.0]), np.array([10.0, 5.0, 5.0]))
    plain = c2_space(s1, f1.surface_points, world_rotations(f1.rotation, rng_box.grid(5.0)))
    R = world_rotations(f1.rotation, rng_box.sample(2000, rng))
    assert _all_valid(s1, f1, plain.vertices, R) < 0.0
    certified = c2_certified(s1, f1.surface_points, f1.rotation, rng_box, step=5.0)
    assert certified.volume < plain.volume


def test_per_face_tightening_bounds_every_small_rotation(s1, rng):
    """Soundness of the per-face bound itself: for rotations D by at most theta about random
    axes and points u = y + c, y in the frustum, a_i . (D^T u - u) <= t_i on every face i."""
    from scipy.spatial.transform import Rotation

    from cspace_gym.spaces.orientation_space import rotation_tightening
    from cspace_gym.spaces.viewing import frame_geometry

    for frame in (None, "tcp"):
        geo = frame_geometry(s1, "s1", frame)
        theta = np.radians(3.75)
        t = rotation_tightening(s1, "s1", frame, theta)
        A = geo.device.viewing_polytope().A
        V = geo.device.frustum.vertices
        w = rng.dirichlet(np.ones(len(V)), size=4000)
        U = np.vstack([V, w @ V]) + geo.c                       # vertices and interior points
        axes = rng.normal(size=(4000, 3))
        phi = theta * np.sqrt(rng.uniform(size=4000))
        phi[:50] = theta                                        # the extreme angle
        D = Rotation.from_rotvec(axes / np.linalg.norm(axes, axis=1)[:, None] * phi[:, None]).as_matrix()
        idx = rng.integers(len(U), size=4000)
        disp = np.einsum("nji,nj->ni", D, U[idx]) - U[idx]      # D^T u - u
        assert np.all(disp @ A.T <= t[None, :] + 1e-9)
        # never looser than the uniform theta * max |u|; for the lens frame much tighter on the
        # near and far planes (for the TCP, 602 mm behind the lens, every |a x u| is large)
        uniform = theta * np.linalg.norm(V + geo.c, axis=1).max()
        assert t.max() <= uniform + 1e-9
        if frame is None:
            assert t.min() < 0.6 * uniform


def test_per_face_certification_keeps_more_than_uniform(s1, f1):
    """The per-face tightening is sound (test above) and keeps more volume than lowering every
    face by the uniform theta * r_max of the first version (measured: 7.0 % -> 8.8 % of C3)."""
    from cspace_gym.spaces.viewing import device_space, frame_geometry

    box = OrientationRange(np.array([-10.0, -5.0, -5.0]), np.array([10.0, 5.0, 5.0]))
    new = c2_certified(s1, f1.surface_points, f1.rotation, box, step=2.5)
    theta = box.cell_deviation(2.5)
    geo = frame_geometry(s1, "s1", None)
    r = float(np.linalg.norm(geo.device.frustum.vertices + geo.c, axis=1).max())
    old = device_space(s1, "s1", f1.surface_points, world_rotations(f1.rotation, box.grid(2.5)), tighten=theta * r)
    assert new.volume > 1.15 * old.volume
    assert new.meta["tighten_per_face_mm"].shape == (len(s1.device("s1").viewing_polytope().b),)


BOXES = {"5/5/5": ([-5.0] * 3, [5.0] * 3), "10/5/5": ([-10.0, -5.0, -5.0], [10.0, 5.0, 5.0]),
         "10/10/10": ([-10.0] * 3, [10.0] * 3)}


def test_interpolation_bound_holds_inside_grid_cells(rng):
    """The bound behind the certification: for orientations e inside a grid cell,
    x . R(e) v <= max over the cell's corners of x . R(e_k) v + kappa |v| |x| (random frames,
    vectors, directions); and it is not loose: the worst case seen is a sizeable part of it."""
    from cspace_gym.orientation import RangeGrid
    from scipy.spatial.transform import Rotation

    box = OrientationRange(np.array([-10.0, -10.0, -10.0]), np.array([10.0, 10.0, 10.0]))
    step = 5.0
    h = box.spacing(step)
    kappa = box.interpolation_bound(step)
    worst = 0.0
    for trial in range(200):
        grid = RangeGrid(box, step, Rotation.random(random_state=trial).as_matrix())
        lo = box.lo + h * rng.integers(0, 4, size=3)                  # a random cell
        corners = lo + h * np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, -1).T
        inner = lo + h * rng.uniform(0.3, 0.7, size=(50, 3))
        v = rng.normal(size=3) * 300.0
        x = rng.normal(size=(50, 3))
        Rk = world_rotations(grid.R_frame, corners) @ v             # (8, 3)
        Re = world_rotations(grid.R_frame, inner) @ v               # (50, 3)
        excess = (x @ Re.T) - (x @ Rk.T).max(axis=1, keepdims=True)  # (50 directions, 50 orientations)
        bound = kappa * np.linalg.norm(v) * np.linalg.norm(x, axis=1, keepdims=True)
        assert np.all(excess <= bound + 1e-9)
        worst = max(worst, float((excess / bound).max()))
    assert worst > 0.1


def test_swept_vectors_cover_the_range(rng):
    """RangeGrid.swept: every R(e) v of the range lies in hull(points) grown by eps (checked
    through the support function in random directions)."""
    from cspace_gym.orientation import RangeGrid

    box = OrientationRange(np.array(BOXES["10/5/5"][0]), np.array(BOXES["10/5/5"][1]))
    f = world_rotations(np.eye(3), [[20, -30, 10]])[0]
    grid = RangeGrid(box, 2.5, f)
    v = np.array([-230.0, 0.0, 45.0])
    pts, eps = grid.swept(v, tolerance=1.0)
    assert 0 < eps <= 1.0 and len(pts) < len(grid.eulers)
    Re = world_rotations(f, box.sample(5000, rng)) @ v
    x = rng.normal(size=(200, 3))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    assert np.all((x @ Re.T).max(axis=1) <= (x @ pts.T).max(axis=1) + eps + 1e-9)
    zero, e0 = grid.swept(np.zeros(3))
    assert zero.shape == (1, 3) and e0 == 0.0


def test_range_grid_checks_its_rotations(f1):
    from cspace_gym.orientation import RangeGrid

    box = OrientationRange(np.array(BOXES["10/5/5"][0]), np.array(BOXES["10/5/5"][1]))
    R = world_rotations(f1.rotation, box.grid(5.0))
    assert np.allclose(RangeGrid.from_rotations(box, 5.0, R).R_frame, f1.rotation)
    with pytest.raises(ValueError, match="nodes"):
        RangeGrid.from_rotations(box, 2.5, R)
    with pytest.raises(ValueError, match="not the grid"):
        RangeGrid.from_rotations(box, 5.0, R[::-1])


@pytest.mark.parametrize("box,device,frame", [("5/5/5", "s1", None), ("10/5/5", "s1", None),
                                              ("10/10/10", "s1", "tcp"), ("10/10/10", "s2", None),
                                              ("10/5/5", "s2", "tcp")])
def test_certified_range_keeps_the_robust_set(comet, f1, rng, box, device, frame):
    """Target: certified volume >= 90 % of the robust set (Monte Carlo over 2000
    orientations of the range, ``c2_sampled``, an outer estimate) for boxes up to +-10 deg per
    axis, camera and projector, lens and TCP frames; and every extreme viewpoint of the
    certified space is valid for all of those orientations."""
    rb = OrientationRange(np.array(BOXES[box][0]), np.array(BOXES[box][1]))
    cert = c2_certified(comet, f1.surface_points, f1.rotation, rb, step=2.5, device=device, frame=frame)
    robust = c2_sampled(comet, f1.surface_points, f1.rotation, rb, 2000, rng, device=device, frame=frame)
    assert cert.volume >= 0.90 * robust.volume
    assert cert.volume <= robust.volume
    assert np.all(robust.convex.reduced().contains(cert.vertices, tol=1e-6))


@pytest.mark.parametrize("box,device,frame", [("10/10/10", "s1", "tcp"), ("10/10/10", "s2", None)])
def test_certified_range_sound_with_error_and_depth(comet, f1, rng, box, device, frame):
    """Soundness with the kinematic-error box and the depth limits, other device and frame:
    10^4 random orientations of the range, 400 of the extreme viewpoints and 20 samples."""
    rb = OrientationRange(np.array(BOXES[box][0]), np.array(BOXES[box][1]))
    err = np.array([1.0, 1.0, 2.0]) if comet.kinematic_error is None else comet.kinematic_error
    space = c2_certified(comet, f1.surface_points, f1.rotation, rb, step=2.5, device=device, frame=frame,
                         accuracy=True, kinematic_error=err)
    R_P = world_rotations(f1.rotation, rb.sample(10_000, rng)) @ comet.frame_offset(space.frame)[:3, :3]
    V = space.vertices
    positions = np.vstack([V[rng.choice(len(V), min(400, len(V)), replace=False)], space.sample(20, rng)])
    assert _all_valid(comet, f1, positions, R_P, frame=frame, device=device, kinematic_error=err) >= 0.0
