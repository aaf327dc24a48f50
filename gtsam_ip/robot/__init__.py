"""The robot: the Fetch model, its kinematics (Pinocchio; no pybullet here), inverse
kinematics with two backends, and collision checks (coal).

=================  ==========================================================================
module             holds
=================  ==========================================================================
``model``          URDF loading (continuous joints bounded to [-pi, pi]), joints, limits, the
                   Fetch's joint groups and tuck pose, serial chains as reduced models
``kinematics``     ``Kinematics``: ``T_base_frame(q, frame)``, ``frame_poses``, ``frame_jacobian``
``ik``             ``IKResult``, ``IKSolver``, ``PinocchioIK``, ``make_ik`` (by backend name)
``tracik``         ``TracIKSolver``: TRAC-IK through pytracik behind the same interface
``collision``      ``CollisionChecker``: self-collision, boxes (the table), point clouds
``config``         ``RobotConfig`` (``IKConfig``, ``CollisionConfig``)
=================  ==========================================================================

Nothing is imported here: import the module you need (``from gtsam_ip.robot.ik import make_ik``).
"""
