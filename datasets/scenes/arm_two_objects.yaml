# Two textured boxes side by side, touching; the Fetch's arm pushes them apart.
# World frame = table frame: origin at the centre of the table top, x away from the robot,
# y to the robot's left, z up. Lengths in metres, angles in degrees (joints in radians).
name: arm_two_objects
description: >
  A cracker box and a tea box touching side by side, seen by the Fetch head camera, pushed
  by the Fetch's arm (the robot is simulated; frames are taken with the arm tucked). The
  first push slides the tea box away from the robot along the cracker box, out of contact;
  the second is planned: the cracker box goes where the potential field of the other
  object's centroid and the table's edge sends it, the angle sampled around it.
table:
  size: [0.6, 1.0]
  height: 0.72
  friction: 0.5
  texture: {type: procedural, seed: 111, style: wood}
objects:
  - name: cracker_box
    kind: box
    size: [0.07, 0.16, 0.2]
    mass: 0.35
    friction: 0.5
    texture: {type: procedural, seed: 211}
    pose: {x: -0.1, y: 0.06}
  - name: tea_box
    kind: box
    size: [0.08, 0.12, 0.08]
    mass: 0.2
    friction: 0.5
    texture: {type: procedural, seed: 212, style: blobs}
    pose: {x: -0.1, y: -0.08}
robot:
  base: {x: -0.8, y: 0.0, yaw_deg: 0}
  torso_lift: 0.35
  head_pan: 0.0
  head_tilt: 0.75
pusher: arm
push_seed: 0
pushes:
  # The tea box away from the robot (+x): the hand comes down behind its near side.
  - {object: tea_box, direction_deg: 0, distance: 0.12}
  # The cracker box along the potential field's direction (sampled, sigma 0.4 rad).
  - {object: cracker_box, distance: 0.08}
