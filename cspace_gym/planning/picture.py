"""Output files of a plan: ``plan.glb`` (the part, the occluders, the features and, per
viewpoint, the frustum of every device in the viewpoint's own colour), ``plan.png`` (a
matplotlib picture of the same: per viewpoint the reference device's pyramid up to its middle
viewing plane) and ``plan.txt`` (the table)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..check import device_poses
from ..demo import frustum_mesh

#: One colour per viewpoint (RGB 0-255), cycled (matplotlib's tab10).
COLOURS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
           (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]


def write_plan_outputs(out: Path, scene, plan, table: str) -> list[str]:
    """Write plan.glb, plan.png and plan.txt to ``out``; returns the file names."""
    import trimesh

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sc = trimesh.Scene()
    part = scene.object_body.mesh.copy()
    part.visual.face_colors = [170, 170, 175, 255]
    sc.add_geometry(part, geom_name=scene.object_body.name)
    for b in scene.occluders:
        m = b.mesh.copy()
        m.visual.face_colors = [230, 140, 40, 255]
        sc.add_geometry(m, geom_name=b.name)
    owner = {n: k for k, vp in enumerate(plan.viewpoints) for n in vp.features}
    for f in scene.features:
        c = COLOURS[owner[f.name] % len(COLOURS)] if f.name in owner else (0, 0, 0)
        pts = f.surface_points
        sc.add_geometry(trimesh.points.PointCloud(pts, colors=[[*c, 255]] * len(pts)), geom_name=f"feature_{f.name}")
    for k, vp in enumerate(plan.viewpoints):
        c = COLOURS[k % len(COLOURS)]
        for name in scene.sensor.device_names:
            T = device_poses(scene.sensor, vp.pose, None, name)[0]
            fm = frustum_mesh(scene.sensor.device(name).frustum, T)
            fm.visual.face_colors = [*c, 70]
            sc.add_geometry(fm, geom_name=f"viewpoint{k + 1}_{name}")
    sc.export(str(out / "plan.glb"))
    _picture(out / "plan.png", scene, plan)
    (out / "plan.txt").write_text(table + "\n")
    return ["plan.glb", "plan.png", "plan.txt"]


def _picture(path: Path, scene, plan) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(9, 7))
    ax = fig.add_subplot(projection="3d")
    om = scene.object_body.mesh
    ax.add_collection3d(Poly3DCollection(om.vertices[om.faces], facecolor=(0.65, 0.65, 0.68, 0.6),
                                         edgecolor=(0.3, 0.3, 0.3, 0.15), linewidth=0.2))
    for b in scene.occluders:
        ax.add_collection3d(Poly3DCollection(b.mesh.vertices[b.mesh.faces], facecolor=(0.9, 0.55, 0.15, 0.9)))
    allp = [om.vertices]
    ref = scene.sensor.reference
    fr = scene.sensor.device(ref).frustum
    by_name = {f.name: f for f in scene.features}
    for k, vp in enumerate(plan.viewpoints):
        c = np.array(COLOURS[k % len(COLOURS)]) / 255
        T = vp.pose
        V = fr.vertices
        plane = V[4:8] if len(V) == 12 else V[-4:]          # the middle viewing plane (or the far one)
        W = plane @ T[:3, :3].T + T[:3, 3]
        for w in W:
            ax.plot(*np.stack([T[:3, 3], w]).T, color=c, lw=0.7)
        ax.plot(*np.vstack([W, W[:1]]).T, color=c, lw=0.9)
        ax.scatter(*T[:3, 3], color=c, s=40)
        ax.text(*T[:3, 3], f" {k + 1}", color=c)
        pts = np.vstack([by_name[n].surface_points for n in vp.features])
        ax.scatter(*pts.T, color=c, s=10)
        allp += [W, T[:3, 3][None]]
    lost = [by_name[n].surface_points for n in plan.uncoverable if n in by_name]
    if lost:
        ax.scatter(*np.vstack(lost).T, color="black", marker="x", s=20)
    allp = np.vstack(allp)
    c, r = allp.mean(0), (allp.max(0) - allp.min(0)).max() / 2
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.view_init(elev=28, azim=-125)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    opt = "exact for the orientation set O" if plan.status == "optimal" else plan.status
    ax.set_title(f"{scene.name}: {plan.count} viewpoints ({opt}), greedy {plan.greedy_count}, "
                 f"one per feature {plan.per_feature_count}")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
