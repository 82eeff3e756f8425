"""Scene files: the built-ins load with the right units and frames, and every validation rule gives
one SceneError naming the file, the key path and the reason."""
import copy

import numpy as np
import pytest
import trimesh
import yaml

from cspace_gym.robot import RobotModel
from cspace_gym.scene import SCENE_DIR, SceneError, builtin_scenes, load_scene
from cspace_gym.sensor import RC_VISARD_PLANES
from cspace_gym.spaces import c7_space
from cspace_gym.spaces.workspace import KinematicRegion, ShellRegion
from cspace_gym.transforms import NULL_ORIENTATION, apply, euler_zyx, pose


@pytest.fixture(scope="module")
def academic():
    return load_scene("academic")


@pytest.fixture(scope="module")
def comet():
    return load_scene("comet")


def test_builtins_load(academic, comet):
    assert set(builtin_scenes()) >= {"academic", "comet"}
    assert academic.sensor.device_names == ["s1", "s2", "s3", "s4"]
    assert [f.name for f in academic.features] == ["f1", "f2", "f3"]
    assert [b.name for b in academic.occluders] == ["kappa1", "kappa2"]
    assert academic.sensor.device("s2").depth_limits == (450.0, None)
    assert academic.robot.workspace == ("shell", 1000.0, 1800.0)
    np.testing.assert_allclose(academic.sensor.device("s3").frustum.planes, RC_VISARD_PLANES)
    assert comet.sensor.device_names == ["s1", "s2"] and [f.name for f in comet.features] == ["f1"]
    assert [b.name for b in comet.occluders] == ["kappa1"]
    assert comet.orientation.relative_to == "f1"
    assert load_scene(SCENE_DIR / "comet.yaml").name == "comet"   # by path too


def test_units_and_frames(academic):
    T = academic.object_pose
    for fw, fo in zip(academic.features, academic.object_features):
        np.testing.assert_allclose(fw.pose, T @ fo.pose, atol=1e-12)
        np.testing.assert_allclose(fw.surface_points, apply(T, fo.surface_points), atol=1e-9)
    np.testing.assert_allclose(academic.feature("f2").position, apply(T, [[75, 150, 20]])[0])
    np.testing.assert_allclose(academic.feature("f2").rotation, T[:3, :3] @ euler_zyx([0, 20, 0]), atol=1e-12)
    f3 = academic.feature("f3")
    assert f3.kind == "convex" and f3.length == 40 and f3.height == 40
    # occluders placed in the object frame; the regular solids are centred on their position
    np.testing.assert_allclose(academic.occluders[0].mesh.centroid, apply(T, [[-67.5, 0, 240]])[0], atol=1e-6)
    np.testing.assert_allclose(academic.occluders[1].mesh.centroid, apply(T, [[117.5, 100, 445]])[0], atol=1e-6)
    # the object box's top face is the object's z = 0 plane
    lo, hi = academic.object_body.mesh.bounds
    np.testing.assert_allclose([lo[2], hi[2]], [T[2, 3] - 20, T[2, 3]])
    np.testing.assert_allclose(hi[:2] - lo[:2], [400, 400])
    # device transforms chain through parents
    s = academic.sensor
    np.testing.assert_allclose(s.transforms["s2"], pose([217, 0, 8], [0, -20, 0]))
    s3 = pose([348, -81, 42], [0.34, 0.56, 0.52])
    np.testing.assert_allclose(s.transforms["s3"], s3)
    np.testing.assert_allclose(s.transforms["s4"], s3 @ pose([65, 0, 0]))
    np.testing.assert_allclose(s.tcp, [0, 0, 602])


def test_rotations(academic, comet):
    R = academic.rotations()
    assert R.shape == (1, 3, 3)
    np.testing.assert_allclose(R[0], academic.object_pose[:3, :3] @ NULL_ORIENTATION @ euler_zyx([0, 6.64, 0]))
    # optical axis close to the object's -z (6.64 deg tilt)
    assert np.isclose(np.degrees(np.arccos(-R[0][:, 2] @ academic.object_pose[:3, 2])), 6.64)
    Rc = comet.rotations()
    np.testing.assert_allclose(Rc[0], comet.feature("f1").rotation @ NULL_ORIENTATION @ euler_zyx([0, 15, 0]))
    np.testing.assert_allclose(comet.rotations("object"), academic.object_pose[:3, :3] @ NULL_ORIENTATION
                               @ euler_zyx([[0, 15, 0]]), atol=1e-12)


def test_builtin_object_placement_is_reachable(academic, comet):
    """The measured figures quoted in cspace_gym/scene.py and the YAML comments."""
    for scene, d_mid, shell_min, kin_min in ((academic, 1443, 357, 478), (comet, 1366, 366, 600)):
        R = scene.rotations()[0]
        p = scene.feature("f1").position - 600.0 * R[:, 2]          # s1 at the middle working distance
        shell = ShellRegion.from_robot(scene.robot)
        kin = KinematicRegion.from_robot(RobotModel(mount=scene.robot.mount, base=scene.robot.base,
                                                    workspace=("kinematic",)), R)
        assert round(float(np.linalg.norm(p - scene.robot.base[:3, 3]))) == d_mid
        assert shell.margin(p[None])[0] >= shell_min - 0.5
        assert kin.margin(p[None])[0] >= kin_min - 0.5
        space = c7_space(scene.sensor, scene.features, R[None])
        pts = space.sample(5000, np.random.default_rng(0))
        assert shell.contains(pts).all() and kin.contains(pts).all()
        assert np.all(scene.feature("f1").position[:2] > [1000, -300])   # in front of the robot


def test_orientation_range_and_set(tmp_path):
    data = _comet_data()
    data["orientation"] = {"relative_to": "object", "range": {"alpha_z": [-10, 10], "beta_y": [-5, 5]}}
    sc = load_scene(_write(tmp_path, data))
    assert sc.orientation.kind == "range" and sc.orientation.step == 2.5
    assert sc.rotations().shape == (9 * 5, 3, 3)
    data["orientation"]["step"] = 5.0
    assert load_scene(_write(tmp_path, data)).rotations().shape == (5 * 3, 3, 3)
    data["orientation"] = {"set": [[0, 0, 0], [0, 10, 0]]}
    assert load_scene(_write(tmp_path, data)).rotations().shape == (2, 3, 3)


def test_fov_device_and_kinematic_workspace(tmp_path):
    data = _comet_data()
    data["sensor"]["devices"][1] = {"name": "s2", "parent": "s1", "xyz": [217.0, 0.0, 8.0],
                                    "euler_zyx": [0.0, -20.0, 0.0], "fov": [70.8, 43.6], "depth": [200, 1000],
                                    "depth_limits": [450, None]}
    data["sensor"]["max_incidence"] = 45
    data["sensor"]["kinematic_error"] = [70, 70, 50]
    data["robot"]["workspace"] = "kinematic"
    sc = load_scene(_write(tmp_path, data))
    s2 = sc.sensor.device("s2")
    assert s2.frustum.source == "fov" and s2.depth_limits == (450.0, None)
    np.testing.assert_allclose(s2.frustum.fov, [70.8, 43.6])
    assert sc.sensor.max_incidence == 45 and s2.max_incidence is None
    np.testing.assert_allclose(sc.sensor.kinematic_error, [70, 70, 50])
    assert sc.robot.workspace == ("kinematic",)


def test_user_scene_with_relative_stl_mesh(tmp_path):
    (tmp_path / "parts").mkdir()
    trimesh.creation.box([40, 30, 20]).export(tmp_path / "parts" / "bracket.stl")
    plate = trimesh.creation.box([300, 200, 10])
    plate.apply_translation([0, 0, -5])
    plate.export(tmp_path / "parts" / "plate.stl")
    data = _comet_data()
    data["object"] = {"xyz": [1000, 100, 200], "euler_zyx": [30, 0, 0], "mesh": "parts/plate.stl"}
    data["occluders"].append({"name": "bracket", "mesh": "parts/bracket.stl", "xyz": [0, 80, 150]})
    sc = load_scene(_write(tmp_path, data, "cell.yaml"))
    T = pose([1000, 100, 200], [30, 0, 0])
    np.testing.assert_allclose(sc.occluders[1].mesh.centroid, apply(T, [[0, 80, 150]])[0], atol=1e-6)
    np.testing.assert_allclose(sc.object_body.mesh.bounds[1][2], 200.0, atol=1e-9)
    assert sc.object_body.mesh.is_watertight


# ---------------------------------------------------------------------------- validation
def _comet_data():
    return yaml.safe_load((SCENE_DIR / "comet.yaml").read_text())


def _write(tmp_path, data, name="scene.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _fails(tmp_path, data, key, reason):
    path = _write(tmp_path, data)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    err = info.value
    assert isinstance(err, ValueError)
    msg = str(err)
    assert str(path) in msg and key in msg and reason in msg, msg
    assert err.key == key and err.file == str(path)
    return msg


def _edit(fn):
    data = _comet_data()
    fn(data)
    return data


def test_error_unknown_key(tmp_path):
    _fails(tmp_path, _edit(lambda d: d["sensor"]["devices"][1].update(colour="blue")),
           "sensor.devices[1].colour", "unknown key")
    _fails(tmp_path, _edit(lambda d: d.update(robots={})), "robots", "unknown key")


def test_error_missing_field(tmp_path):
    _fails(tmp_path, _edit(lambda d: d["features"][0].pop("xyz")), "features[0].xyz", "missing required field")
    _fails(tmp_path, _edit(lambda d: d.pop("sensor")), "sensor", "missing required field")
    _fails(tmp_path, _edit(lambda d: d["sensor"]["devices"][1].pop("planes")), "sensor.devices[1].planes",
           "missing required field")


def test_error_wrong_type(tmp_path):
    _fails(tmp_path, _edit(lambda d: d["features"][0].update(length="fifty")), "features[0].length",
           "expected a number")
    _fails(tmp_path, _edit(lambda d: d["object"].update(xyz=[1, 2])), "object.xyz", "expected 3 numbers")
    _fails(tmp_path, _edit(lambda d: d.update(features={"f1": 1})), "features", "expected a list")


def test_error_file_not_found(tmp_path):
    _fails(tmp_path, _edit(lambda d: d["occluders"].append({"name": "b", "mesh": "nowhere/b.stl"})),
           "occluders[1].mesh", "file not found")
    with pytest.raises(SceneError, match="file not found"):
        load_scene(tmp_path / "missing.yaml")
    with pytest.raises(SceneError, match="not a built-in scene"):
        load_scene("no_such_scene")


def test_error_non_watertight_mesh(tmp_path):
    box = trimesh.creation.box([40, 30, 20])
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-1], process=False)
    assert not open_box.is_watertight
    open_box.export(tmp_path / "open.stl")
    _fails(tmp_path, _edit(lambda d: d["occluders"].append({"name": "b", "mesh": "open.stl"})),
           "occluders[1].mesh", "not watertight")


def test_error_nan(tmp_path):
    _fails(tmp_path, _edit(lambda d: d["object"].update(xyz=[1200, float("nan"), 300])), "object.xyz[1]",
           "must be finite")
    _fails(tmp_path, _edit(lambda d: d["sensor"].update(tcp=[0, 0, float("inf")])), "sensor.tcp[2]", "must be finite")


def test_error_near_far_and_fov_from_domain_models(tmp_path):
    def fov_device(fov, depth):
        def fn(d):
            dev = d["sensor"]["devices"][1]
            dev.pop("planes")
            dev.update(fov=fov, depth=depth)
        return fn
    _fails(tmp_path, _edit(fov_device([70.8, 43.6], [1000, 200])), "sensor.devices[1].depth",
           "near: must be smaller than far")
    _fails(tmp_path, _edit(fov_device([190, 43.6], [200, 1000])), "sensor.devices[1].fov",
           "must lie strictly between 0 and 180")
    _fails(tmp_path, _edit(lambda d: d["sensor"]["devices"][0].update(planes=[[800, 780, 520], [400, 396, 266]])),
           "sensor.devices[0].planes", "distances must increase")
    _fails(tmp_path, _edit(lambda d: d["robot"].update(workspace={"shell": [1800, 1000]})), "robot.workspace",
           "r_min < r_max")
    _fails(tmp_path, _edit(lambda d: d["features"][0].update(kind="bumpy")), "features[0]", "kind must be one of")


def test_error_bad_device_parent(tmp_path):
    _fails(tmp_path, _edit(lambda d: d["sensor"]["devices"][1].update(parent="s9")), "sensor.devices[1].parent",
           "unknown parent device 's9'")
    _fails(tmp_path, _edit(lambda d: d["sensor"]["devices"][0].update(parent="s2")), "sensor.devices[0].parent",
           "reference device")

    def cycle(d):
        d["sensor"]["devices"].append({"name": "s3", "parent": "s4", "planes": RC_VISARD_PLANES})
        d["sensor"]["devices"].append({"name": "s4", "parent": "s3", "planes": RC_VISARD_PLANES})
    _fails(tmp_path, _edit(cycle), "sensor.devices[2].parent", "cyclic parent chain")


def test_error_duplicate_names(tmp_path):
    _fails(tmp_path, _edit(lambda d: d["features"].append(copy.deepcopy(d["features"][0]))), "features[1].name",
           "duplicate name 'f1'")
    _fails(tmp_path, _edit(lambda d: d["sensor"]["devices"][1].update(name="s1")), "sensor.devices[1].name",
           "duplicate name 's1'")


def test_error_orientation(tmp_path):
    _fails(tmp_path, _edit(lambda d: d["orientation"].update(relative_to="f7")), "orientation.relative_to",
           "feature name")
    _fails(tmp_path, _edit(lambda d: d["orientation"].update(set=[[0, 0, 0]])), "orientation.euler_zyx",
           "exactly one of")
