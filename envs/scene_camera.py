"""The env's ``rgb_array`` frame: a fixed scene camera (robot, object, occluders, features) with the
reference device's current frustum drawn over it (its 12 or 8 edges projected with the camera's
pinhole model, no pybullet body is added)."""
from __future__ import annotations

import numpy as np

from .sim import projection_from_fov

WIDTH, HEIGHT, FOV_Y = 320, 240, 50.0
FRUSTUM_RGB = (255, 220, 0)


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """OpenCV-convention camera pose (z forward, x right, y down) looking from eye at target."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def _frustum_edges(sensor, T_ref) -> list[tuple[np.ndarray, np.ndarray]]:
    dev = sensor.device(sensor.reference)
    rects = []
    for d, w, h in dev.frustum.planes:
        c = np.array([[-w / 2, -h / 2, d], [w / 2, -h / 2, d], [w / 2, h / 2, d], [-w / 2, h / 2, d]])
        rects.append(c @ T_ref[:3, :3].T + T_ref[:3, 3])
    edges = []
    for r in rects:
        edges += [(r[i], r[(i + 1) % 4]) for i in range(4)]
    o = T_ref[:3, 3]
    edges += [(o, v) for v in rects[-1]]
    return edges


def scene_image(cell, task=None) -> np.ndarray:
    """(HEIGHT, WIDTH, 3) uint8 view of the cell with the current frustum."""
    obj = cell.scene.object_pose[:3, 3]
    base = cell.base[:3, 3]
    target = (obj + base) / 2 + np.array([0.0, 0.0, 500.0])
    eye = target + np.array([0.0, -3200.0, 900.0])
    T_cam = look_at(eye, target)
    proj = projection_from_fov(FOV_Y, WIDTH / HEIGHT, 100.0, 10000.0)
    rgb, _, _ = cell.sim.render(T_cam, proj, WIDTH, HEIGHT)
    rgb = rgb.copy()
    f = (HEIGHT / 2) / np.tan(np.radians(FOV_Y / 2))
    for p, q in _frustum_edges(cell.sensor, cell.reached_pose()):
        s = np.linspace(0.0, 1.0, 200)[:, None]
        X = (p + s * (q - p) - T_cam[:3, 3]) @ T_cam[:3, :3]
        X = X[X[:, 2] > 1.0]
        u = (f * X[:, 0] / X[:, 2] + WIDTH / 2).astype(int)
        v = (f * X[:, 1] / X[:, 2] + HEIGHT / 2).astype(int)
        keep = (u >= 0) & (u < WIDTH) & (v >= 0) & (v < HEIGHT)
        rgb[v[keep], u[keep]] = FRUSTUM_RGB
    return rgb
