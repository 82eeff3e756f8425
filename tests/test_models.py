"""Domain models are validated at construction: one ValueError naming the field and why."""
import numpy as np
import pytest

from cspace_gym import Feature, Frustum, ImagingDevice, Sensor, comet_pro_ae
from cspace_gym.transforms import pose


@pytest.mark.parametrize("fov", [0.0, -10.0, 180.0, 200.0])
def test_fov_out_of_range(fov):
    with pytest.raises(ValueError, match=r"fov_x: must lie strictly between 0 and 180"):
        Frustum.from_fov(fov, 30, 100, 500)
    with pytest.raises(ValueError, match=r"fov_y"):
        Frustum.from_fov(40, fov, 100, 500)


@pytest.mark.parametrize("near,far", [(500, 500), (600, 500)])
def test_near_not_below_far(near, far):
    with pytest.raises(ValueError, match=r"near: must be smaller than far"):
        Frustum.from_fov(50, 30, near, far)


def test_non_positive_near():
    with pytest.raises(ValueError, match=r"near: must be positive"):
        Frustum.from_fov(50, 30, 0, 500)


def test_planes_not_increasing():
    with pytest.raises(ValueError, match=r"planes: distances must increase"):
        Frustum.from_planes([[400, 396, 266], [400, 588, 392], [800, 780, 520]])
    with pytest.raises(ValueError, match=r"planes: distances must increase"):
        Frustum.from_planes([[800, 780, 520], [400, 396, 266]])


def test_planes_bad_shape_and_sizes():
    with pytest.raises(ValueError, match=r"planes: expected shape nx3"):
        Frustum.from_planes([[400, 396], [800, 780]])
    with pytest.raises(ValueError, match=r"planes: widths and heights must be positive"):
        Frustum.from_planes([[400, 0, 266], [800, 780, 520]])


def test_negative_feature_length():
    with pytest.raises(ValueError, match=r"feature f: length: must be non-negative"):
        Feature.from_euler("f", [0, 0, 0], length=-1)
    with pytest.raises(ValueError, match=r"feature f: height: must be non-negative"):
        Feature.from_euler("f", [0, 0, 0], length=10, height=-5, kind="concave")


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_inf_anywhere(bad):
    with pytest.raises(ValueError, match=r"must be finite"):
        Frustum.from_planes([[400, 396, bad], [800, 780, 520]])
    with pytest.raises(ValueError, match=r"fov_x: must be finite"):
        Frustum.from_fov(bad, 30, 100, 500)
    with pytest.raises(ValueError, match=r"feature f: position: must be finite"):
        Feature.from_euler("f", [0, bad, 0])
    with pytest.raises(ValueError, match=r"feature f: euler_zyx: must be finite"):
        Feature.from_euler("f", [0, 0, 0], [bad, 0, 0])
    with pytest.raises(ValueError, match=r"feature f: length: must be finite"):
        Feature.from_euler("f", [0, 0, 0], length=bad)
    with pytest.raises(ValueError, match=r"sensor tcp: must be finite"):
        Sensor([comet_pro_ae().devices[0]], tcp=[0, 0, bad])
    with pytest.raises(ValueError, match=r"sensor kinematic_error: must be finite"):
        Sensor([comet_pro_ae().devices[0]], kinematic_error=[bad, 1, 1])


def test_zero_normal():
    with pytest.raises(ValueError, match=r"feature f: normal: zero vector has no direction"):
        Feature.from_normal("f", [0, 0, 0], [0, 0, 0])


def test_rotation_not_orthonormal():
    T = np.eye(4)
    T[:3, :3] = [[1, 0.1, 0], [0, 1, 0], [0, 0, 1]]
    with pytest.raises(ValueError, match=r"feature f: pose rotation: rotation matrix is not orthonormal"):
        Feature("f", T)
    T = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match=r"determinant -1"):
        Feature("f", T)
    dev = comet_pro_ae().devices[0]
    bad = pose([1, 0, 0]) * 1.0
    bad[:3, :3] *= 2
    with pytest.raises(ValueError, match=r"sensor transforms\[s2\] rotation: rotation matrix is not orthonormal"):
        Sensor([dev, ImagingDevice("s2", dev.frustum)], {"s2": bad})


def test_feature_kind_rules():
    with pytest.raises(ValueError, match=r"kind must be one of"):
        Feature.from_euler("f", [0, 0, 0], length=10, kind="round")
    with pytest.raises(ValueError, match=r"a planar feature has height 0"):
        Feature.from_euler("f", [0, 0, 0], length=10, height=3)
    with pytest.raises(ValueError, match=r"needs a positive height"):
        Feature.from_euler("f", [0, 0, 0], length=10, kind="convex")


def test_sensor_rules():
    dev = comet_pro_ae().devices[0]
    with pytest.raises(ValueError, match=r"duplicate device names"):
        Sensor([dev, dev])
    with pytest.raises(ValueError, match=r"sensor reference: 'x' is not one of"):
        Sensor([dev], reference="x")
    with pytest.raises(ValueError, match=r"missing the pose of device 's2'"):
        Sensor([dev, ImagingDevice("s2", dev.frustum)])
    with pytest.raises(ValueError, match=r"depth_limits z_min must be < z_max"):
        ImagingDevice("s2", dev.frustum, depth_limits=(700, 500))


def test_frustum_vertex_counts():
    assert len(Frustum.from_planes([[400, 396, 266], [600, 588, 392], [800, 780, 520]]).vertices) == 12
    assert len(Frustum.from_planes([[200, 284, 160], [600, 853, 480], [1000, 1422, 800]]).vertices) == 8
    assert len(Frustum.from_fov(51.5, 35.5, 400, 800).vertices) == 8


def test_frustum_from_fov_matches_tangent():
    f = Frustum.from_fov(51.5, 35.5, 400, 800)
    assert f.planes[0, 1] == pytest.approx(2 * 400 * np.tan(np.radians(51.5 / 2)))
    assert f.fov == pytest.approx((51.5, 35.5))
    assert f.is_exact and f.polytope.volume == pytest.approx(f.volume, rel=1e-12)


def test_non_convex_twelve_vertex_frustum_is_inner_approximation():
    """s1's datasheet planes bulge (height slope 0.63 then 0.64): the halfspace form is a
    conservative convex subset, losing a documented sliver."""
    f = comet_pro_ae().device("s1").frustum
    assert not f.is_exact
    assert 0 < f.approximation_loss < 0.005
    # every point of the halfspace form lies in the true (piecewise) frustum
    pts = f.polytope.sample(2000, np.random.default_rng(0))
    d0, w0, h0 = f.planes[0]
    for (da, wa, ha), (db, wb, hb) in zip(f.planes[:-1], f.planes[1:]):
        sel = (pts[:, 2] >= da) & (pts[:, 2] <= db)
        t = (pts[sel, 2] - da) / (db - da)
        assert np.all(np.abs(pts[sel, 0]) <= (wa + t * (wb - wa)) / 2 + 1e-9)
        assert np.all(np.abs(pts[sel, 1]) <= (ha + t * (hb - ha)) / 2 + 1e-9)
