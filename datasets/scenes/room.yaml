# A static room-scale scene: moving_camera's four objects on a table in the middle of a 5 x 4 m
# room, seen by a camera 1.44-1.56 m above the floor looking across the room at the walls and
# the furniture: most pixels 1-3.5 m away (the sensor's range), where the depth noise grows.
# World frame = table frame: origin at the centre of the table top, z up, the floor at
# z = -0.72; the room spans x -2.5..2.5, y -2..2. Lengths in metres.
# Textures are moderate, as a room's are (SIFT finds 500-900 keypoints per frame, most on the
# nearer surfaces): plaster walls with a few pictures, plain ceiling and sofa, wood with little
# contrast at this distance, the carpet and the bookshelf's books ('noise') the richest.
name: room
description: >
  Four textured objects on a table in a 5 x 4 m room with 2.5 m walls and a ceiling, a
  wardrobe, a bookshelf and a sofa; nothing moves but the camera: 100 frames 1.44-1.56 m above
  the floor along the room's south side, panning 70 degrees from the north wall to the east
  wall, about 1.1 cm and 0.7 degrees per frame, most pixels 1-3.5 m away.
table:
  size: [0.6, 1.0]
  height: 0.72
  friction: 0.5
  texture: {type: procedural, seed: 103, style: wood}
room:
  size: [5.0, 4.0]
  height: 2.5
  center: [0.0, 0.0]
  floor_texture: {type: procedural, seed: 201, style: noise}        # a carpet
  wall_texture: {type: procedural, seed: 202, style: plaster}       # painted, a few pictures
  wall_textures:
    north: {type: procedural, seed: 203, style: wood}               # one panelled wall
  ceiling_texture: {type: none, color: [0.93, 0.93, 0.92]}          # out of view
  furniture:
    - name: wardrobe
      size: [0.6, 1.0, 2.0]
      pose: {x: 2.2, y: 0.3}
      texture: {type: procedural, seed: 204, style: wood}
    - name: bookshelf
      size: [1.0, 0.35, 1.6]
      pose: {x: 0.5, y: 1.825}
      texture: {type: procedural, seed: 205, style: noise}
    - name: sofa
      size: [1.6, 0.8, 0.8]
      pose: {x: -1.4, y: 1.6}
      texture: {type: none, color: [0.3, 0.33, 0.4]}
objects:
  - name: cereal_box
    kind: box
    size: [0.07, 0.16, 0.2]
    mass: 0.35
    friction: 0.5
    texture: {type: procedural, seed: 41}
    pose: {x: 0.03, y: 0.02, yaw_deg: 15}
  - name: soup_can
    kind: cylinder
    radius: 0.04
    height: 0.12
    mass: 0.3
    friction: 0.5
    texture: {type: procedural, seed: 42}
    pose: {x: -0.08, y: 0.15}
  - name: tea_box
    kind: box
    size: [0.09, 0.13, 0.08]
    mass: 0.2
    friction: 0.5
    texture: {type: procedural, seed: 43, style: blobs}
    pose: {x: -0.06, y: -0.14, yaw_deg: -20}
  - name: ball
    kind: sphere
    radius: 0.045
    mass: 0.15
    friction: 0.5
    rolling_friction: 0.01
    texture: {type: procedural, seed: 44}
    pose: {x: 0.1, y: -0.18}
camera_trajectory:  # looking north over the table, then turning east to the wardrobe
  waypoints:
    - {position: [-1.1, -1.05, 0.78], look_at: [-0.5, 2.0, -0.3]}
    - {position: [-0.85, -1.15, 0.8], look_at: [0.6, 2.0, -0.2]}
    - {position: [-0.6, -1.25, 0.84], look_at: [1.7, 1.5, 0.0]}
    - {position: [-0.35, -1.3, 0.8], look_at: [2.5, 0.4, -0.2]}
    - {position: [-0.1, -1.3, 0.74], look_at: [2.5, -0.9, -0.4]}
  frames_per_segment: [25, 25, 25, 24]
render:
  rate_hz: 15.0
