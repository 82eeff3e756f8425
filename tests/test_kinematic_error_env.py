"""The kinematic-error branch (C4) through the env: the built-in scene ``comet_kinematic`` (the
paper's C6 case with a +-5 / +-5 / +-10 mm error box). A pose inside C3 (and every other
constraint) but outside the C4 erosion fails through the env on the kinematic constraint
alone, while the same action in the error-free ``comet`` scene succeeds, rendering included."""
import gymnasium as gym
import numpy as np
import pytest

import envs  # noqa: F401
from cspace_gym.integrate import integrate
from cspace_gym.scene import load_scene

FIXED = "CSpaceGym/ViewpointSearch-v0"


def test_scene_declares_the_error_box():
    sc = load_scene("comet_kinematic")
    np.testing.assert_array_equal(sc.sensor.kinematic_error, [5.0, 5.0, 10.0])
    assert load_scene("comet").sensor.kinematic_error is None


@pytest.fixture(scope="module")
def envs_pair():
    kin = gym.make(FIXED, scene="comet_kinematic").unwrapped
    plain = gym.make(FIXED, scene="comet").unwrapped
    yield kin, plain
    kin.close()
    plain.close()


def _in_c3_outside_c4(env, rng, n=60):
    """Actions of the env's task whose poses lie in the joint C-space without the error box but
    outside it with the box: sampled in the convex part of C1-C5/C7 without C4, minus the C4 one,
    for orientations drawn from the action distribution, kept where the analytic check passes
    every constraint but the kinematic one (occlusion, workspace)."""
    task = env.task
    amap, sensor = task.action_map, task.scene.sensor
    box = amap.position_box()
    out = []
    for _ in range(40):
        a = amap.sample(1, rng)
        R = amap.rotations(a)
        kw = dict(bodies=(), robot=None, occlusion=None, volumes=False)
        loose = integrate(sensor, list(task.targets), R, kinematic_error=None, **kw)
        tight = integrate(sensor, list(task.targets), R, kinematic_error=True, **kw)
        if loose.is_empty:
            continue
        P = loose.space().convex.intersect(box)
        if P.is_empty:
            continue
        pos = P.sample(20, rng)
        if not tight.is_empty:
            pos = pos[~tight.space().convex.contains(pos)]
        if not len(pos):
            continue
        T = np.broadcast_to(np.eye(4), (len(pos), 4, 4)).copy()
        T[:, :3, :3], T[:, :3, 3] = R[0], pos
        m = task.check.margins(T)          # keep the poses that only the error box rejects
        others = np.logical_and.reduce([v > 0 if k.group == "occlusion" else v >= 0
                                        for k, v in m.items() if k.group != "kinematic"])
        for Ti in T[others]:
            act = amap.action(Ti)
            if act is not None:
                out.append(act)
        if len(out) >= n:
            break
    return out


def test_pose_inside_c3_outside_c4_fails_through_the_env(envs_pair):
    kin, plain = envs_pair
    kin.reset(seed=0)
    plain.reset(seed=0)
    assert [f.name for f in kin.task.targets] == [f.name for f in plain.task.targets] == ["f1"]
    rng = np.random.default_rng(4)
    failed_on_kinematic_only = confirmed_without_error = 0
    for a in _in_c3_outside_c4(kin, rng):
        _, _, te, _, info = kin.step(a)
        keys = {str(k) for k in info["constraints"]}
        assert {"kinematic[s1]", "kinematic[s2]"} <= keys         # the branch runs
        assert not te and not info["success"]
        violated = [k for k, v in info["constraints"].items() if not v]
        assert violated and all(k.group == "kinematic" for k in violated), violated
        failed_on_kinematic_only += 1
        _, _, te2, _, info2 = plain.step(a)                       # no error box: the same pose
        if info2["ik_ok"] and info2["collision_free"] is not False:
            assert info2["in_cspace"], info2["violated"]
            confirmed_without_error += bool(info2["success"])
    assert failed_on_kinematic_only >= 20
    assert confirmed_without_error >= 10, confirmed_without_error


def test_oracle_respects_the_error_box(envs_pair):
    """The oracle samples the eroded space: its poses pass the kinematic constraint with margin
    >= 0 and succeed."""
    kin, _ = envs_pair
    kin.reset(seed=1)
    rng = np.random.default_rng(9)
    wins = 0
    for _ in range(10):
        _, _, te, _, info = kin.step(kin.sample_valid_action(rng))
        assert all(v >= 0 for k, v in info["margins"].items() if k.group == "kinematic")
        wins += bool(info["success"])
    assert wins >= 9
