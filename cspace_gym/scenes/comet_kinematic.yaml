# The paper's C6 occlusion case (comet.yaml) with a kinematic error (C4): the robot places the
# sensor within +-5 mm in x and y and +-10 mm along the viewing direction of the commanded pose
# (reference lens axes), so a viewpoint is valid only if every pose of that error box is (the
# C-space is C3..C7 eroded by the box, an exact Minkowski difference). The env exercises the
# kinematic-error branch with it: gym.make("CSpaceGym/ViewpointSearch-v0", scene="comet_kinematic").
# Otherwise identical to comet.yaml: COMET Pro AE (camera s1 + fringe projector s2), feature f1,
# occluder kappa1, orientation beta_y = 15 deg relative to f1.
# Millimetres and degrees; Euler angles Z-Y-X [alpha_z, beta_y, gamma_x].
#
# Placement: as in academic.yaml, the object frame is at world (1200, 0, 300), 1200 mm in front
# of the robot on a 300 mm table: s1 600 mm from f1 along its optical axis is 1366 mm from the
# base origin (366 mm inside the 1000-1800 mm shell) and reachable by the FANUC M-20iA
# (kinematic margin 600 mm); measured in tests/test_scene.py.
name: comet_kinematic
description: "Paper's C6 case with a kinematic error box of +-5 / +-5 / +-10 mm (C4)"
sensor:
  reference: s1
  tcp: [0, 0, 602]
  kinematic_error: [5, 5, 10]      # half widths (mm) along the s1 lens axes
  devices:
    - name: s1
      planes: [[400, 396, 266], [600, 588, 392], [800, 780, 520]]
    - name: s2
      parent: s1
      xyz: [217.0, 0.0, 8.0]
      euler_zyx: [0.0, -20.0, 0.0]
      planes: [[200, 284, 160], [600, 853, 480], [1000, 1422, 800]]
  housings:                        # bodies the sensor carries (collision, rendering), in device frames
    # COMET Pro AE casing, 330 x 150 x 160 mm (an estimate from the device transforms, not a datasheet
    # drawing): x -70 ... +260 holds the camera lens (x = 0) and the projector s2 (x = 217) with
    # margin, y +-75, z -161 ... -1: its front face 1 mm behind the s1 lens plane, so no frustum (a
    # pyramid in front of its lens) contains any part of it; s2 (lens at z = +8, tilted 20 deg
    # towards the camera) lies inside its outline with its whole viewing pyramid in z > 8.
    - {name: comet, device: s1, shape: box, size: [330, 150, 160], xyz: [95, 0, -81]}
    # Bracket, 60 x 60 mm section (the flange is 62 mm across), along the s1 z axis through tool0
    # (z = -250 in s1, robot.mount) from 20 mm in front of the flange face to the casing's back face
    # (z -230 ... -161). The 20 mm gap: the URDF's link_4 is one r = 90 mm cylinder enveloping the
    # wrist up to 77 mm past J5 (23 mm short of the flange face), so a bracket touching the flange
    # would "collide" with it at every J5 bend beyond about 60 deg (measured: -5.6 mm at J5 = 69 deg
    # with an 80 mm section and a 5 mm gap). Move it with robot.mount.
    - {name: bracket, device: s1, shape: box, size: [60, 60, 69], xyz: [0, 0, -195.5]}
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
