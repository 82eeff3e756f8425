# The paper's C6 occlusion case: one ZEISS COMET Pro AE (camera s1 + fringe projector s2),
# feature f1, occluder kappa1, orientation beta_y = 15 deg relative to f1.
# Millimetres and degrees; Euler angles Z-Y-X [alpha_z, beta_y, gamma_x].
#
# Placement: as in academic.yaml, the object frame is at world (1200, 0, 300), 1200 mm in front
# of the robot on a 300 mm table: s1 600 mm from f1 along its optical axis is 1366 mm from the
# base origin (366 mm inside the 1000-1800 mm shell) and reachable by the FANUC M-20iA
# (kinematic margin 600 mm); measured in tests/test_scene.py.
name: comet
description: "Paper's C6 case: COMET Pro AE, f1, kappa1, beta_y = 15 w.r.t. f1"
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
  shape: {box: [400, 400, 20]}     # top face on the object's z = 0 plane
features:
  - {name: f1, xyz: [0, 0, 0], euler_zyx: [0, 0, 0], length: 50, kind: planar}
occluders:
  - {name: kappa1, shape: icosahedron, edge: 14.0, xyz: [-67.5, 0, 240]}
robot:
  model: fanuc_m20ia
  xyz: [0, 0, 0]
  euler_zyx: [0, 0, 0]
  mount: {xyz: [0, 0, 250], euler_zyx: [0, 0, 0]}
  workspace: {shell: [1000, 1800]}
orientation:
  relative_to: f1
  euler_zyx: [0, 15, 0]
