# A realistic-scale cell: a machined plate (22 578 triangles, generated with manifold3d by
# cspace_gym/machined.py: six cylindrical pockets, a rounded rectangular pocket, three bosses, a
# rib, a 25 deg chamfer along +x, twelve through holes), five fixture clamps, the two-device
# ZEISS COMET Pro AE (camera s1 + fringe projector s2) and an orientation range of +-5 deg per
# axis about the null orientation (sensor looking down the object's z axis).
# Millimetres and degrees; Euler angles Z-Y-X [alpha_z, beta_y, gamma_x]. Object frame: top face
# of the plate at z = 0, plate centred in x and y; the features' coordinates are the faces of
# cspace_gym/machined.py (POCKETS, RECT_POCKET, BOSSES, RIB, CHAMFER_X/CHAMFER_DEG), checked
# against the mesh in tests/test_machined.py.
name: machined
description: "Machined plate (22 578 triangles), 21 features, 5 clamps, COMET Pro AE, +-5 deg range"
sensor:
  reference: s1
  tcp: [0, 0, 602]
  devices:
    - name: s1
      planes: [[400, 396, 266], [600, 588, 392], [800, 780, 520]]
    - name: s2
      parent: s1
      xyz: [217.0, 0.0, 8.0]
      euler_zyx: [0.0, -20.0, 0.0]
      planes: [[200, 284, 160], [600, 853, 480], [1000, 1422, 800]]
object:
  xyz: [1200, 0, 300]
  euler_zyx: [0, 0, 0]
  shape: machined_plate
features:
  # pocket floors (planar) and pockets (concave: square at the mouth and at the floor)
  - {name: p2_floor, xyz: [-120, 60, -10], length: 16}
  - {name: p3_floor, xyz: [-50, -80, -12], length: 14}
  - {name: p4_floor, xyz: [40, 80, -18], length: 18}
  - {name: p6_floor, xyz: [10, -10, -8], length: 24}
  - {name: rect_floor, xyz: [-45, 45, -10], length: 20}
  - {name: p1_pocket, xyz: [-120, -70, 0], length: 20, height: 15, kind: concave}
  - {name: p5_pocket, xyz: [110, -75, 0], length: 20, height: 12, kind: concave}
  # boss tops and the rib
  - {name: b1_top, xyz: [80, 10, 15], length: 14}
  - {name: b2_top, xyz: [-140, -5, 12], length: 12}
  - {name: b3_top, xyz: [125, 60, 20], length: 13}
  - {name: rib_top, xyz: [-30, 112, 20], length: 6}
  # top face
  - {name: t1, xyz: [-90, -110, 0], length: 24}
  - {name: t2, xyz: [0, 50, 0], length: 24}
  - {name: t3, xyz: [60, -40, 0], length: 24}
  - {name: t4, xyz: [-90, 10, 0], length: 24}
  - {name: t5, xyz: [130, -10, 0], length: 24}
  - {name: t6, xyz: [-10, -90, 0], length: 24}
  - {name: t7, xyz: [-155, 40, 0], length: 20}
  # the 25 deg chamfer (normal (sin 25, 0, cos 25)); z = -(x - 150) tan 25
  - {name: ch1, xyz: [165, -40, -6.994615], euler_zyx: [0, 25, 0], length: 14}
  - {name: ch2, xyz: [165, 0, -6.994615], euler_zyx: [0, 25, 0], length: 14}
  - {name: ch3, xyz: [165, 40, -6.994615], euler_zyx: [0, 25, 0], length: 14}
occluders:
  # fixture clamps (object frame): arms over the plate edges and a tall post
  - {name: clamp1, shape: {box: [50, 30, 20]}, xyz: [-170, -95, 10]}
  - {name: clamp2, shape: {box: [50, 30, 20]}, xyz: [-170, 95, 10]}
  - {name: clamp3, shape: {box: [30, 40, 20]}, xyz: [0, -125, 10]}
  - {name: clamp4, shape: {box: [40, 30, 16]}, xyz: [170, 100, 20]}
  - {name: clamp5, shape: {box: [24, 24, 70]}, xyz: [60, -130, 35]}
robot:
  model: fanuc_m20ia
  xyz: [0, 0, 0]
  euler_zyx: [0, 0, 0]
  mount: {xyz: [0, 0, 250], euler_zyx: [0, 0, 0]}
  workspace: {shell: [1000, 1800]}
orientation:
  relative_to: object
  range: {alpha_z: [-5, 5], beta_y: [-5, 5], gamma_x: [-5, 5]}
  step: 5
