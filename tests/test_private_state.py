"""No module keeps state in another module's objects: caches are declared fields of the class that
fills them, the interior hint is a public attribute, and no module imports another's privates."""
import re
from dataclasses import replace
from pathlib import Path

import numpy as np

from cspace_gym import Feature, comet_pro_ae, world_rotations
from cspace_gym.polytope import Polytope
from cspace_gym.spaces import c3_space
from cspace_gym.spaces.viewing import frame_geometry

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cspace_gym", "envs", "agents")


def _sources():
    for pkg in PACKAGES:
        yield from sorted((ROOT / pkg).rglob("*.py"))


def test_no_instance_dict_writes_and_no_private_imports():
    hits = []
    private_import = re.compile(r"^\s*from\s+\S+\s+import\s+(\([^)]*\)|.*)", re.M)
    for path in _sources():
        text = path.read_text()
        rel = path.relative_to(ROOT)
        hits += [f"{rel}: __dict__" for _ in re.finditer(r"__dict__", text)]
        for m in private_import.finditer(text):
            names = [n.strip().split(" as ")[0] for n in m.group(1).strip("()").split(",")]
            hits += [f"{rel}: imports {n}" for n in names if n.startswith("_") and not n.startswith("__")]
    assert not hits, "\n".join(hits)


def test_sensor_and_device_caches_are_their_own_fields():
    sensor = comet_pro_ae()
    g = frame_geometry(sensor, "s2", "tcp")
    assert sensor.positioning_frame("s2", "tcp") is g                      # computed once per pair
    np.testing.assert_allclose(g.t_P_d, (sensor.device_in_reference("s2") @ [0, 0, 0, 1])[:3] - [0, 0, 602])
    dev = sensor.device("s1")
    P = dev.viewing_polytope()
    assert dev.viewing_polytope() is P
    fresh = replace(dev, max_incidence=30.0)                               # a new device gets a new cache
    assert fresh.viewing_polytope() is not P and fresh == replace(dev, max_incidence=30.0)
    assert dev == replace(dev) and "_viewing" not in repr(dev)             # the cache is no part of the value


def test_interior_hint_is_public_and_survives_cspace_intersection():
    sensor = comet_pro_ae()
    f1 = Feature.from_euler("f1", [0, 0, 0], length=50)
    R = world_rotations(f1.rotation, [[0, 10, 0]])[0]
    a, b = c3_space(sensor, f1, R), c3_space(sensor, f1, R, device="s2")
    assert a.convex.interior_hint is not None
    joint = a.intersect(b)
    np.testing.assert_array_equal(joint.convex.interior_hint, a.convex.interior_hint)
    box = Polytope.box([0, 0, 0], [2, 2, 2])
    assert box.interior_hint is None and np.isclose(box.volume, 8.0)
    hinted = Polytope.box([0, 0, 0], [2, 2, 2]).with_interior_hint([0.5, 0.5, 0.5])
    np.testing.assert_array_equal(hinted.interior_point(), [0.5, 0.5, 0.5])   # used: inside by > 1e-3
    outside = Polytope.box([0, 0, 0], [2, 2, 2]).with_interior_hint([5, 5, 5])
    np.testing.assert_allclose(outside.interior_point(), [1, 1, 1], atol=1e-9)  # ignored: the LP's centre
    np.testing.assert_allclose(hinted.reduced().interior_hint, [0.5, 0.5, 0.5])
