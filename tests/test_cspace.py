"""CSpace and Polytope utilities: empty spaces, holes, export, degenerate input."""
import numpy as np
import pytest
import trimesh

from cspace_gym import CSpace, Polytope, world_rotations
from cspace_gym.spaces import c3_space


def test_polytope_box_volume_vertices_and_sampling():
    p = Polytope.box([0, 0, 0], [1, 2, 3])
    assert p.volume == pytest.approx(6.0)
    assert len(p.vertices) == 8
    x = p.sample(1000, np.random.default_rng(0))
    assert p.contains(x).all()
    c, r = p.chebyshev
    assert r == pytest.approx(0.5)


def test_polytope_empty_and_unbounded():
    empty = Polytope.box([0, 0, 0], [1, 1, 1]).intersect(Polytope.box([2, 2, 2], [3, 3, 3]))
    assert empty.is_empty and empty.volume == 0.0 and len(empty.vertices) == 0
    flat = Polytope.box([0, 0, 0], [1, 1, 0])  # measure zero counts as empty
    assert flat.is_empty
    half = Polytope(np.array([[0, 0, 1.0]]), np.array([1.0]))
    with pytest.raises(ValueError, match="unbounded"):
        half.is_empty


def test_from_points_rejects_coplanar_points():
    with pytest.raises(ValueError, match="span no volume"):
        Polytope.from_points([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])


def test_reduced_keeps_the_set(s1, f1):
    R = world_rotations(f1.rotation, [[a, 0, 0] for a in range(-10, 11, 2)])
    space = c3_space(s1, f1, R)
    red = space.convex.reduced()
    assert len(red.A) < len(space.convex.A)
    pts = np.random.default_rng(1).uniform(space.vertices.min(0), space.vertices.max(0), (5000, 3))
    keep = np.abs(space.convex.slack(pts)) > 1e-7
    assert np.array_equal(red.contains(pts[keep]), space.convex.contains(pts[keep]))


def test_holes_are_removed_from_membership_sampling_and_volume():
    outer = Polytope.box([0, 0, 0], [10, 10, 10])
    hole = Polytope.box([0, 0, 0], [5, 10, 10])
    space = CSpace(outer, np.eye(3), holes=[hole])
    assert space.volume == pytest.approx(500.0, rel=1e-9)
    P = space.sample(2000, np.random.default_rng(0))
    assert (P[:, 0] >= 5 - 1e-9).all()
    assert not space.contains([[1, 1, 1]])[0] and space.contains([[7, 1, 1]])[0]
    assert space.margin([[7, 5, 5]])[0] == pytest.approx(2.0)


@pytest.mark.parametrize("ext", ["stl", "ply", "obj", "glb"])
def test_export_roundtrip(tmp_path, s1, f1, ext):
    space = c3_space(s1, f1, world_rotations(f1.rotation, [[0, 10, 0]]))
    path = tmp_path / f"c3.{ext}"
    space.export(str(path))
    loaded = trimesh.load(str(path), force="mesh")
    assert loaded.is_watertight
    assert loaded.volume == pytest.approx(space.volume, rel=1e-5)


def test_export_rejects_unknown_format_and_empty(tmp_path, s1, f1):
    space = c3_space(s1, f1, world_rotations(f1.rotation, [[0, 0, 0]]))
    with pytest.raises(ValueError, match="unsupported format"):
        space.export(str(tmp_path / "x.step"))
    empty = CSpace(Polytope.box([0, 0, 0], [1, 1, 1]).intersect(Polytope.box([2, 2, 2], [3, 3, 3])), np.eye(3))
    with pytest.raises(ValueError, match="empty"):
        empty.export(str(tmp_path / "x.stl"))
    assert not (tmp_path / "x.stl").exists()


def test_to_trimesh_is_a_volume(s1, f1):
    mesh = c3_space(s1, f1, world_rotations(f1.rotation, [[0, 0, 0]])).to_trimesh()
    assert mesh.is_volume


def test_vertices_are_the_convex_part_even_with_holes():
    cube = CSpace(Polytope.box([0, 0, 0], [10, 10, 10]), np.eye(3))
    holed = cube.subtract(Polytope.box([4, 4, 4], [6, 6, 6]))         # a hole inside: the mesh gains 8 vertices
    corners = np.array([[x, y, z] for x in (0, 10) for y in (0, 10) for z in (0, 10)], float)
    for space in (cube, holed):
        V = space.vertices
        assert len(V) == 8
        np.testing.assert_allclose(np.sort(V, axis=0), np.sort(corners, axis=0))
    assert len(cube.mesh_vertices) == 8
    inner = {(x, y, z) for x in (4, 6) for y in (4, 6) for z in (4, 6)}
    assert {tuple(v) for v in np.round(holed.mesh_vertices, 6)} == {tuple(c) for c in corners} | inner
