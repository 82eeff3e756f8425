"""C2 (paper Eq. CV2): orientation sets with both engines, the paper's discretisation figures,
and the certified continuous orientation range."""
import numpy as np
import pytest

from cspace_gym import OrientationRange, check_viewpoint, euler_grid, world_rotations
from cspace_gym.spaces import c2_certified, c2_space
from cspace_gym.spaces.orientation_space import C2_ENGINES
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


def _all_valid(sensor, feature, positions, R_P, chunk=200_000):
    """Every (position, rotation) pair passes the pointwise check."""
    n, m = len(positions), len(R_P)
    worst = np.inf
    for i in range(n):
        T = make_transform(R_P, np.broadcast_to(positions[i], (m, 3)))
        worst = min(worst, check_viewpoint(sensor, feature, T).margin.min())
    return worst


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

    from cspace_gym.spaces.orientation_space import certification_tightening
    from cspace_gym.spaces.viewing import frame_geometry

    for frame in (None, "tcp"):
        geo = frame_geometry(s1, "s1", frame)
        theta = np.radians(3.75)
        t = certification_tightening(s1, "s1", frame, theta)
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
