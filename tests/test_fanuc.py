"""Kinematics of the FANUC M-20iA: URDF (via pybullet) vs numpy FK vs the reference, and OPW IK.

Near-singular test poses are skipped with this criterion (documented in ``_regular``):
|q5| < 1 deg (wrist singularity), wrist centre closer than 1 mm to the J1 axis (shoulder
singularity), or |sin| of the elbow angle below 1e-3 (arm stretched / folded).
"""

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from envs import fanuc  # noqa: E402
from envs.sim import Simulator  # noqa: E402

URDF = ROOT / "envs" / "assets" / "fanuc_m20ia.urdf"
N_IK = 10_000

# zero-pose link origins from the reference (m)
REF_ZERO_ORIGINS_M = {
    "link_1": (0, 0, 0.525), "link_2": (0.150, 0, 0.525), "link_3": (0.150, 0, 1.315),
    "link_4": (0.150, 0, 1.565), "link_5": (0.985, 0, 1.565), "link_6": (1.085, 0, 1.565),
    "flange": (1.085, 0, 1.565), "tool0": (1.085, 0, 1.565), "base": (0, 0, 0.525),
}


def _rot_err_deg(Ra, Rb):
    """Rotation angle of Ra^T Rb in degrees, batched: ||Ra - Rb||_F = 2 sqrt(2) sin(angle / 2)
    (well conditioned near 0, unlike arccos of the trace)."""
    f = np.linalg.norm(Ra - Rb, axis=(-2, -1))
    return np.degrees(2.0 * np.arcsin(np.clip(f / (2.0 * np.sqrt(2.0)), 0.0, 1.0)))


def _regular(q):
    """Mask of joint vectors away from the OPW singularities (see module docstring)."""
    frames = fanuc.link_frames(q)
    wc = frames[:, 4, :3, 3]  # link_5 origin = wrist centre
    r_axis = np.hypot(wc[:, 0], wc[:, 1])
    # elbow angle: between the upper arm (J2 -> J3) and J3 -> wrist centre
    u = frames[:, 2, :3, 3] - frames[:, 1, :3, 3]
    v = wc - frames[:, 2, :3, 3]
    sin_elbow = np.linalg.norm(np.cross(u, v), axis=1) / (
        np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
    return (np.abs(q[:, 4]) >= 1.0) & (r_axis >= 1.0) & (sin_elbow >= 1e-3)


@pytest.fixture(scope="module")
def ik_cases():
    rng = np.random.default_rng(12345)
    q = fanuc.random_joint_vectors(N_IK, rng)
    q = q[_regular(q)]
    return q, fanuc.forward_kinematics(q)


def test_urdf_matches_constants():
    root = ET.parse(URDF).getroot()
    joints = {j.get("name"): j for j in root.iter("joint")}
    for i, name in enumerate(fanuc.JOINT_NAMES):
        j = joints[name]
        assert j.get("type") == "revolute"
        xyz = np.array(j.find("origin").get("xyz").split(), float) * 1e3
        np.testing.assert_allclose(xyz, fanuc.JOINT_ORIGINS_MM[i])
        np.testing.assert_allclose(np.array(j.find("axis").get("xyz").split(), float),
                                   fanuc.JOINT_AXES[i])
        lim = j.find("limit")
        np.testing.assert_allclose([float(lim.get("lower")), float(lim.get("upper"))],
                                   fanuc.JOINT_LIMITS_RAD[i])
        assert abs(np.degrees(float(lim.get("velocity"))) - fanuc.JOINT_VELOCITY_DEG_S[i]) < 1e-3
        assert float(lim.get("effort")) > 0
    masses = [float(m.get("value")) for m in root.iter("mass")]
    assert 200 < sum(masses) < 240
    assert {lk.get("name") for lk in root.iter("link")} == set(fanuc.LINK_NAMES) | {
        "base", "flange", "tool0"}
    assert not list(root.iter("mesh"))


def test_fanuc_module_does_not_import_pybullet():
    code = "import sys; import envs.fanuc; assert 'pybullet' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)


def test_numpy_zero_pose_matches_reference():
    frames = fanuc.link_frames(np.zeros(6))
    for i, name in enumerate(fanuc.LINK_NAMES[1:]):
        np.testing.assert_allclose(frames[i, :3, 3], np.array(REF_ZERO_ORIGINS_M[name]) * 1e3,
                                   atol=1e-9)
        np.testing.assert_allclose(frames[i, :3, :3], np.eye(3), atol=1e-12)
    T = fanuc.forward_kinematics(np.zeros(6))
    # tool0 z = flange +x, tool0 x = flange +z, tool0 y = flange -y
    np.testing.assert_allclose(T[:3, :3], [[0, 0, 1], [0, -1, 0], [1, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [1085, 0, 1565], atol=1e-9)


def test_pybullet_fk_matches_reference_and_numpy():
    rng = np.random.default_rng(7)
    base = np.eye(4)
    base[:3, :3] = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    base[:3, 3] = [250.0, -400.0, 100.0]
    names = list(fanuc.LINK_NAMES[1:]) + ["tool0"]
    with Simulator() as sim:
        sim.load_urdf("robot", URDF)
        sim.load_urdf("moved", URDF, base_pose_mm=base)
        sim.set_joint_angles("robot", np.zeros(6))
        for name, xyz in REF_ZERO_ORIGINS_M.items():
            np.testing.assert_allclose(sim.link_pose("robot", name)[:3, 3], np.array(xyz) * 1e3,
                                       atol=1e-3)
        np.testing.assert_allclose(sim.link_pose("moved", "base_link"), base, atol=1e-3)
        qs = fanuc.random_joint_vectors(200, rng)
        frames = fanuc.link_frames(qs)
        tool = fanuc.forward_kinematics(qs)
        worst_pos = worst_rot = 0.0
        for q, fr, tl in zip(qs, frames, tool):
            sim.set_joint_angles("robot", q)
            sim.set_joint_angles("moved", q)
            np.testing.assert_allclose(sim.joint_angles("robot"), q, atol=1e-9)
            for k, name in enumerate(names):
                expect = tl if name == "tool0" else fr[k]
                for body, T0 in (("robot", np.eye(4)), ("moved", base)):
                    got = sim.link_pose(body, name)
                    want = T0 @ expect
                    worst_pos = max(worst_pos, np.abs(got[:3, 3] - want[:3, 3]).max())
                    worst_rot = max(worst_rot, np.abs(got[:3, :3] - want[:3, :3]).max())
    assert worst_pos <= 1e-3, worst_pos  # 1e-6 m (pybullet stores link frames in float32)
    assert worst_rot <= 1e-6, worst_rot


def test_fk_batch_shapes():
    q = np.zeros((3, 6))
    assert fanuc.forward_kinematics(q).shape == (3, 4, 4)
    assert fanuc.link_frames(q).shape == (3, 6, 4, 4)
    assert fanuc.forward_kinematics(np.zeros(6)).shape == (4, 4)
    with pytest.raises(ValueError):
        fanuc.forward_kinematics(np.zeros(5))


def test_ik_batch_roundtrip(ik_cases):
    q, T = ik_cases
    assert len(q) > 0.9 * N_IK
    sols, valid = fanuc.inverse_kinematics_batch(T)
    assert sols.shape == (len(q), 8, 6) and valid.shape == (len(q), 8)
    assert np.all(valid.any(axis=1))
    assert np.all(np.isnan(sols[~valid]))
    s = sols[valid]
    assert np.all(fanuc.within_limits(s))
    T_rep = np.broadcast_to(T[:, None], (len(q), 8, 4, 4))[valid]
    T_back = fanuc.forward_kinematics(s)
    assert np.abs(T_back[:, :3, 3] - T_rep[:, :3, 3]).max() <= 1e-6
    assert _rot_err_deg(T_back[:, :3, :3], T_rep[:, :3, :3]).max() <= 1e-6
    # with q_current = the original, one slot reproduces it exactly
    sols_c, valid_c = fanuc.inverse_kinematics_batch(T, q)
    d = np.abs(np.where(valid_c[..., None], sols_c, np.inf) - q[:, None]).max(axis=2)
    assert np.all(d.min(axis=1) <= 1e-6)


def test_ik_single_all_solutions(ik_cases):
    q, T = ik_cases
    rng = np.random.default_rng(3)
    q_cur = q + rng.normal(0.0, 20.0, q.shape)
    all_sols, owner = [], []
    for i, (qi, Ti, qc) in enumerate(zip(q, T, q_cur)):
        sols = fanuc.inverse_kinematics(Ti, qc)
        assert np.abs(sols - qi).max(axis=1).min() <= 1e-6  # the original is among them
        dist = np.linalg.norm(sols - qc, axis=1)
        assert np.all(np.diff(dist) >= 0.0)  # ordered by distance to q_current
        all_sols.append(sols)
        owner.append(np.full(len(sols), i))
    counts = np.array([len(s) for s in all_sols])
    sols, owner = np.concatenate(all_sols), np.concatenate(owner)
    assert np.all(fanuc.within_limits(sols))
    back = fanuc.forward_kinematics(sols)
    assert np.abs(back[:, :3, 3] - T[owner, :3, 3]).max() <= 1e-6
    assert _rot_err_deg(back[:, :3, :3], T[owner, :3, :3]).max() <= 1e-6
    # every batch solution appears in the single-pose list (which adds the 360-deg equivalents)
    sb, vb = fanuc.inverse_kinematics_batch(T)
    assert np.all(counts >= vb.sum(axis=1))
    for i in range(0, len(q), 97):
        for row in sb[i][vb[i]]:
            assert np.abs(all_sols[i] - row).max(axis=1).min() <= 1e-9
    assert counts.max() > 8  # the +-360 deg equivalents of joints 3/4/6 make >8 common


def test_ik_single_equivalents_and_unreachable():
    q = np.array([10.0, 20.0, -30.0, 190.0, 45.0, -250.0])
    sols = fanuc.inverse_kinematics(fanuc.forward_kinematics(q))
    # joint 4: 190 and -170; joint 6: -250 and 110 -> this branch alone gives 4 rows
    branch = sols[np.all(np.abs(sols[:, :3] - q[:3]) < 1e-6, axis=1)
                  & (np.abs(sols[:, 4] - q[4]) < 1e-6)]
    assert len(branch) == 4
    assert set(np.round(branch[:, 3], 6)) == {190.0, -170.0}
    assert set(np.round(branch[:, 5], 6)) == {-250.0, 110.0}
    far = np.eye(4)
    far[:3, 3] = [5000.0, 0.0, 0.0]
    assert fanuc.inverse_kinematics(far).shape == (0, 6)
    sols_b, valid_b = fanuc.inverse_kinematics_batch(far)
    assert not valid_b.any() and np.all(np.isnan(sols_b))
