"""C7: any number of devices, joint spaces per positioning frame, choice of reference device."""
from dataclasses import replace

import numpy as np
import pytest

from cspace_gym import Feature, check_viewpoint, comet_pro_ae, world_rotations
from cspace_gym.budget import DEFAULT_BUDGET
from cspace_gym.integrate import integrate
from cspace_gym.scene import load_scene
from cspace_gym.spaces import c7_space
from cspace_gym.transforms import make_transform


def test_joint_spaces_of_all_devices_are_rigid_translations():
    sc = load_scene("academic")
    # exact volumes (a manifold Boolean of its ~70 holes) rather than the Monte Carlo estimate
    # the default budget uses above 64 holes: translated spaces must have the same volume
    exact = replace(DEFAULT_BUDGET, exact_volume_max_holes=DEFAULT_BUDGET.mesh_max_holes)
    res = integrate(sc.sensor, list(sc.features), sc.rotations(), bodies=[sc.object_body, *sc.occluders],
                    robot=sc.robot, volumes=False, budget=exact)
    s1 = res.space("s1")
    P = s1.sample(500, np.random.default_rng(0))
    for d in ("s2", "s3", "s4"):
        other = res.space(d)
        assert other.volume_estimate().method == "exact"
        assert other.volume == pytest.approx(s1.volume, rel=1e-6)
        t = s1.rotations[0] @ sc.sensor.device_in_reference(d)[:3, 3]
        assert other.contains(P + t).all()


def test_every_device_sees_every_feature_from_joint_samples():
    sc = load_scene("academic")
    space = c7_space(sc.sensor, list(sc.features), sc.rotations())
    assert len(space.meta["devices"]) == 4
    P = space.sample_poses(2000, np.random.default_rng(1))
    chk = check_viewpoint(sc.sensor, list(sc.features), P)
    assert {k for k in chk.margins} >= {f"frustum[s{i}]" for i in range(1, 5)} | {"depth[s2]"}
    assert chk.ok.all()


def test_projector_depth_limit_constrains_the_joint_space():
    """Paper C7 case: f1, s1 + s2, null orientation, s2 limited to 500-700 mm."""
    f1 = Feature.from_euler("f1", [0, 0, 0], length=50)
    R = world_rotations(f1.rotation, [[0, 0, 0]])
    free = c7_space(comet_pro_ae(), [f1], R)
    limited = c7_space(comet_pro_ae(projector_depth_limits=(500, 700)), [f1], R)
    assert 0 < limited.volume < free.volume


def test_choosing_another_reference_device():
    s = comet_pro_ae()
    s2 = s.with_reference("s2")
    assert s2.reference == "s2"
    np.testing.assert_allclose(s2.device_in_reference("s2"), np.eye(4))
    np.testing.assert_allclose(s2.device_in_reference("s1") @ s.device_in_reference("s2"), np.eye(4), atol=1e-12)
    f1 = Feature.from_euler("f1", [0, 0, 0], length=50)
    R1 = world_rotations(f1.rotation, [[0, 0, 0]])[0]
    a = c7_space(s, [f1], R1[None], frame="s2")
    R2 = R1 @ s.device_in_reference("s2")[:3, :3]          # the same physical orientation
    b = c7_space(s2, [f1], R2[None])
    assert a.volume == pytest.approx(b.volume, rel=1e-9)
    P = a.sample(200, np.random.default_rng(2))
    assert b.contains(P, tol=1e-6).all()
    T = make_transform(np.broadcast_to(R2, (len(P), 3, 3)), P)
    assert check_viewpoint(s2, f1, T).ok.all()
