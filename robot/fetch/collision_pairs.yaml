# Link pairs of fetch.urdf that can never touch: the self-collision check skips them
# (gtsam_ip.robot.collision.CollisionChecker). Three groups:
#  adjacent: links joined by a joint; their shapes meet or overlap at the joint by design.
#  apart: pairs whose smallest distance over all configurations within the joint limits is
#    above 1 cm, as found by gtsam_ip.robot.collision.never_touching_pairs(robot, samples=20000,
#    margin_m=0.01, seed=0): 20,000 configurations (half of them with joints at their limits),
#    then a local search minimising each pair's distance. The comment is that distance (m).
#  by_design: the two fingers; prismatic with lower limit 0, their pads are 1.85 mm apart when
#    closed, so they cannot touch (1.8 mm found).
# Every other pair of links is checked. Regenerate after changing any geometry (README.md).
adjacent:
  - [base_link, torso_lift_link]
  - [elbow_flex_link, forearm_roll_link]
  - [elbow_flex_link, upperarm_roll_link]
  - [forearm_roll_link, wrist_flex_link]
  - [gripper_link, l_gripper_finger_link]
  - [gripper_link, r_gripper_finger_link]
  - [gripper_link, wrist_roll_link]
  - [head_pan_link, head_tilt_link]
  - [head_pan_link, torso_lift_link]
  - [shoulder_lift_link, shoulder_pan_link]
  - [shoulder_lift_link, upperarm_roll_link]
  - [shoulder_pan_link, torso_lift_link]
  - [wrist_flex_link, wrist_roll_link]
apart:
  - [base_link, head_pan_link]  # 0.605
  - [base_link, head_tilt_link]  # 0.595
  - [base_link, shoulder_lift_link]  # 0.202
  - [base_link, shoulder_pan_link]  # 0.331
  - [base_link, upperarm_roll_link]  # 0.055
  - [elbow_flex_link, gripper_link]  # 0.045
  - [elbow_flex_link, l_gripper_finger_link]  # 0.129
  - [elbow_flex_link, r_gripper_finger_link]  # 0.129
  - [elbow_flex_link, shoulder_lift_link]  # 0.025
  - [elbow_flex_link, shoulder_pan_link]  # 0.104
  - [elbow_flex_link, wrist_flex_link]  # 0.028
  - [elbow_flex_link, wrist_roll_link]  # 0.037
  - [forearm_roll_link, gripper_link]  # 0.059
  - [forearm_roll_link, l_gripper_finger_link]  # 0.159
  - [forearm_roll_link, r_gripper_finger_link]  # 0.159
  - [forearm_roll_link, shoulder_lift_link]  # 0.062
  - [forearm_roll_link, shoulder_pan_link]  # 0.053
  - [forearm_roll_link, upperarm_roll_link]  # 0.073
  - [forearm_roll_link, wrist_roll_link]  # 0.040
  - [gripper_link, upperarm_roll_link]  # 0.050
  - [gripper_link, wrist_flex_link]  # 0.031
  - [head_pan_link, shoulder_pan_link]  # 0.144
  - [head_tilt_link, shoulder_pan_link]  # 0.134
  - [head_tilt_link, torso_lift_link]  # 0.013
  - [l_gripper_finger_link, upperarm_roll_link]  # 0.071
  - [l_gripper_finger_link, wrist_flex_link]  # 0.131
  - [l_gripper_finger_link, wrist_roll_link]  # 0.101
  - [r_gripper_finger_link, upperarm_roll_link]  # 0.071
  - [r_gripper_finger_link, wrist_flex_link]  # 0.131
  - [r_gripper_finger_link, wrist_roll_link]  # 0.101
  - [shoulder_lift_link, wrist_flex_link]  # 0.044
  - [shoulder_lift_link, wrist_roll_link]  # 0.016
  - [shoulder_pan_link, upperarm_roll_link]  # 0.123
  - [upperarm_roll_link, wrist_flex_link]  # 0.083
  - [upperarm_roll_link, wrist_roll_link]  # 0.079
by_design:
  - [l_gripper_finger_link, r_gripper_finger_link]
