# Two cans in front of a tall box, each touching it, with a finger's width between them.
# World frame = table frame: origin at the centre of the table top, x away from the robot,
# y to the robot's left, z up. Lengths in metres, angles in degrees (joints in radians).
name: cans_and_box
description: >
  A pasta box with a bean can and a squat tuna can touching its near side, seen by the
  Fetch head camera. The first two pushes start between the cans and push each one
  diagonally towards the robot and away from the other; the third slides the box away from
  the robot.
table:
  size: [0.6, 1.0]
  height: 0.72
  friction: 0.5
  texture: {type: procedural, seed: 108, style: wood}
objects:
  - name: pasta_box
    kind: box
    size: [0.08, 0.2, 0.15]
    mass: 0.3
    friction: 0.5
    texture: {type: procedural, seed: 91}
    pose: {x: 0.04, y: 0.0}
  - name: bean_can
    kind: cylinder
    radius: 0.04
    height: 0.12
    mass: 0.3
    friction: 0.5
    texture: {type: procedural, seed: 92, style: blobs}
    pose: {x: -0.04, y: 0.055}
  - name: tuna_can
    kind: cylinder
    radius: 0.045
    height: 0.07
    mass: 0.2
    friction: 0.5
    texture: {type: procedural, seed: 93}
    pose: {x: -0.045, y: -0.06}
robot:
  base: {x: -0.8, y: 0.0, yaw_deg: 0}
  torso_lift: 0.35
  head_pan: 0.0
  head_tilt: 0.75
pushes:
  # The bean can towards the robot and to its left (120 deg), from between the cans (the
  # finger 2.5 mm clear of the box), along the line through its centre.
  - {start: [-0.0125, 0.0074], direction_deg: 120, distance: 0.09}
  # The tuna can towards the robot and to its right (-120 deg), from between the cans.
  - {start: [-0.015, -0.008], direction_deg: -120, distance: 0.09}
  # The box away from the robot (+x), from the middle of its near side: both cans have gone.
  - {start: [-0.015, 0.0], direction_deg: 0, distance: 0.08}
