# Three textured objects in a row, each touching the next; the Fetch's arm separates them.
# World frame = table frame: origin at the centre of the table top, x away from the robot,
# y to the robot's left, z up. Lengths in metres, angles in degrees (joints in radians).
name: arm_three_objects
description: >
  A soup can, a cereal box and a sugar box in a row, touching, seen by the Fetch head camera
  and pushed by the Fetch's arm (frames taken with the arm tucked). The first push slides
  the cereal box (the middle one) away from the robot, out of contact with both neighbours;
  the can and the sugar box are then pushed where the potential field sends them (away from
  the other objects' centroids and the table's edge, the angle sampled around it).
table:
  size: [0.6, 1.0]
  height: 0.72
  friction: 0.5
  texture: {type: procedural, seed: 112, style: wood}
objects:
  - name: soup_can
    kind: cylinder
    radius: 0.04
    height: 0.12
    mass: 0.3
    friction: 0.5
    texture: {type: procedural, seed: 221}
    pose: {x: -0.1, y: 0.12}
  - name: cereal_box
    kind: box
    size: [0.07, 0.16, 0.2]
    mass: 0.35
    friction: 0.5
    texture: {type: procedural, seed: 222}
    pose: {x: -0.1, y: 0.0}
  - name: sugar_box
    kind: box
    size: [0.07, 0.09, 0.14]
    mass: 0.25
    friction: 0.5
    texture: {type: procedural, seed: 223, style: blobs}
    pose: {x: -0.1, y: -0.125}
robot:
  base: {x: -0.8, y: 0.0, yaw_deg: 0}
  torso_lift: 0.35
  head_pan: 0.0
  head_tilt: 0.75
pusher: arm
push_seed: 0
pushes:
  # The cereal box away from the robot (+x), from its near side.
  - {object: cereal_box, direction_deg: 0, distance: 0.12}
  # The can and the sugar box along the potential field (sampled, sigma 0.4 rad).
  - {object: soup_can, distance: 0.08}
  - {object: sugar_box, distance: 0.08}
