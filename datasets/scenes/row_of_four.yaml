# Four textured objects in a row, each touching the next: a can, two boxes and a can.
# World frame = table frame: origin at the centre of the table top, x away from the robot,
# y to the robot's left, z up. Lengths in metres, angles in degrees (joints in radians).
name: row_of_four
description: >
  A soup can, a snack box, a spice box and a tomato can in a row across the table, each
  touching the next, seen by the Fetch head camera. The pushes slide the four out of the row
  in turn, alternately away from and towards the robot, each along its neighbours' sides: the
  snack box away, the soup can back, the spice box back, the tomato can away.
table:
  size: [0.6, 1.0]
  height: 0.72
  friction: 0.5
  texture: {type: procedural, seed: 106, style: wood}
objects:
  - name: soup_can
    kind: cylinder
    radius: 0.035
    height: 0.11
    mass: 0.25
    friction: 0.5
    texture: {type: procedural, seed: 71}
    pose: {x: -0.05, y: 0.175}
  - name: snack_box
    kind: box
    size: [0.08, 0.14, 0.18]
    mass: 0.3
    friction: 0.5
    texture: {type: procedural, seed: 72, style: blobs}
    pose: {x: -0.05, y: 0.07}
  - name: spice_box
    kind: box
    size: [0.09, 0.09, 0.1]
    mass: 0.2
    friction: 0.5
    texture: {type: procedural, seed: 73, style: blobs}
    pose: {x: -0.05, y: -0.045}
  - name: tomato_can
    kind: cylinder
    radius: 0.04
    height: 0.13
    mass: 0.3
    friction: 0.5
    texture: {type: procedural, seed: 74}
    pose: {x: -0.05, y: -0.13}
robot:
  base: {x: -0.8, y: 0.0, yaw_deg: 0}
  torso_lift: 0.35
  head_pan: 0.0
  head_tilt: 0.75
pushes:
  # The snack box away from the robot (+x), from its near side, between its two neighbours.
  - {start: [-0.105, 0.07], direction_deg: 0, distance: 0.12}
  # The soup can back towards the robot (-x), from its far side: its right neighbour has gone.
  - {start: [0.0, 0.175], direction_deg: 180, distance: 0.1}
  # The spice box back towards the robot, from its far side, along the tomato can.
  - {start: [0.01, -0.045], direction_deg: 180, distance: 0.1}
  # The tomato can away from the robot, from its near side: nothing touches it any more.
  - {start: [-0.105, -0.13], direction_deg: 0, distance: 0.12}
