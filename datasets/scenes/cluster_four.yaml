# A 2x2 cluster: two boxes side by side in front, two large tins behind them, every
# neighbour touching. Where the two tins meet the boxes' far sides they leave a gap just
# wide enough for the finger (2-3 mm clear), from which each tin is pushed out diagonally.
# World frame = table frame: origin at the centre of the table top, x away from the robot,
# y to the robot's left, z up. Lengths in metres, angles in degrees (joints in radians).
name: cluster_four
description: >
  A 2x2 cluster seen by the Fetch head camera: a biscuit box and a rice box side by side in
  front, a coffee tin behind the biscuit box and a paint tin behind the rice box, each
  touching its two neighbours. The first two pushes start in the gap between the tins and
  the boxes and push each tin diagonally away from the cluster; the third slides the
  biscuit box back towards the robot along the rice box, the fourth pushes the rice box to
  the robot's right.
table:
  size: [0.6, 1.0]
  height: 0.72
  friction: 0.5
  texture: {type: procedural, seed: 107, style: wood}
objects:
  - name: biscuit_box
    kind: box
    size: [0.08, 0.1, 0.1]
    mass: 0.25
    friction: 0.5
    texture: {type: procedural, seed: 81}
    pose: {x: -0.07, y: 0.05}
  - name: rice_box
    kind: box
    size: [0.08, 0.1, 0.12]
    mass: 0.3
    friction: 0.5
    texture: {type: procedural, seed: 82, style: blobs}
    pose: {x: -0.07, y: -0.05}
  - name: coffee_tin
    kind: cylinder
    radius: 0.05
    height: 0.14
    mass: 0.35
    friction: 0.5
    texture: {type: procedural, seed: 83}
    pose: {x: 0.02, y: 0.05}
  - name: paint_tin
    kind: cylinder
    radius: 0.05
    height: 0.12
    mass: 0.35
    friction: 0.5
    texture: {type: procedural, seed: 84}
    pose: {x: 0.02, y: -0.05}
robot:
  base: {x: -0.8, y: 0.0, yaw_deg: 0}
  torso_lift: 0.35
  head_pan: 0.0
  head_tilt: 0.75
pushes:
  # The coffee tin diagonally away (+x, +y), from the gap between the tins and the boxes,
  # along the line through its centre: it leaves both the paint tin and the biscuit box.
  - {start: [-0.018, 0.0], direction_deg: 53, distance: 0.1}
  # The paint tin diagonally away (+x, -y), from the same gap: it leaves the rice box.
  - {start: [-0.018, 0.0], direction_deg: -53, distance: 0.1}
  # The biscuit box back towards the robot (-x), from its far side, along the rice box.
  - {start: [-0.015, 0.05], direction_deg: 180, distance: 0.08}
  # The rice box to the robot's right (-y), from its left side: the biscuit box has gone.
  - {start: [-0.07, 0.015], direction_deg: -90, distance: 0.07}
