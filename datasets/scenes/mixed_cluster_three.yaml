# A mesh, a can and a box in an L-shaped clump: pybullet_data's duck at the left end of a
# long box, a can at the box's near side.
# World frame = table frame: origin at the centre of the table top, x away from the robot,
# y to the robot's left, z up. Lengths in metres, angles in degrees (joints in radians).
name: mixed_cluster_three
description: >
  pybullet_data's duck (duck_vhacd.obj for collision, a procedural texture on its own UVs)
  touching the left end of a long cracker box, and a soda can touching the box's near side,
  seen by the Fetch head camera. The first push slides the duck away from the robot along
  the box's end, the second pushes the can to the robot's left and back from the box, the
  third pushes the box to the robot's right.
table:
  size: [0.6, 1.0]
  height: 0.72
  friction: 0.5
  texture: {type: procedural, seed: 109, style: wood}
objects:
  - name: cracker_box
    kind: box
    size: [0.08, 0.16, 0.12]
    mass: 0.3
    friction: 0.5
    texture: {type: procedural, seed: 111}
    pose: {x: 0.0, y: 0.0}
  - name: soda_can
    kind: cylinder
    radius: 0.035
    height: 0.12
    mass: 0.25
    friction: 0.5
    texture: {type: procedural, seed: 112}
    pose: {x: -0.075, y: 0.02}
  - name: duck
    kind: mesh
    mesh: pybullet_data:duck.obj
    collision_mesh: pybullet_data:duck_vhacd.obj
    scale: 0.08
    mass: 0.15
    friction: 0.5
    texture: {type: procedural, seed: 113, style: blobs}
    # The duck's file is y-up: a quarter turn about x stands it on the table.
    pose: {x: 0.0, y: 0.1465, roll_deg: 90, yaw_deg: -90}
robot:
  base: {x: -0.8, y: 0.0, yaw_deg: 0}
  torso_lift: 0.35
  head_pan: 0.0
  head_tilt: 0.75
pushes:
  # The duck away from the robot (+x), from its near side, along the box's left end.
  - {start: [-0.061, 0.1465], direction_deg: 0, distance: 0.13}
  # The can to the robot's left and slightly towards it (110 deg), from its right side.
  - {start: [-0.058, -0.027], direction_deg: 110, distance: 0.09}
  # The box to the robot's right (-y), from its left end.
  - {start: [0.0, 0.095], direction_deg: -90, distance: 0.07}
