"""The robot: the Fetch model, its kinematics (Pinocchio; no pybullet here), inverse
kinematics with two backends, collision checks (coal), timed joint trajectories and the push
primitive.

=================  ==========================================================================
module             holds
=================  ==========================================================================
``model``          URDF loading (continuous joints bounded to [-pi, pi]), joints, limits, the
                   Fetch's joint groups and tuck pose, serial chains as reduced models
``kinematics``     ``Kinematics``: ``T_base_frame(q, frame)``, ``frame_poses``, ``frame_jacobian``
``ik``             ``IKResult``, ``IKSolver``, ``PinocchioIK``, ``make_ik`` (by backend name)
``tracik``         ``TracIKSolver``: TRAC-IK through pytracik behind the same interface
``collision``      ``CollisionChecker``: self-collision, boxes (the table), point clouds
``trajectory``     ``JointTrajectory``, ``time_parameterise``: joint paths timed within limits
``push``           ``PushPlanner``: the push primitive (potential-field direction, sampled
                   angle, IK and collision checks) and grasps; ``SupportRect``, ``Obstacle``
``config``         ``RobotConfig`` (``IKConfig``, ``CollisionConfig``, ``MotionConfig``,
                   ``PushConfig``)
=================  ==========================================================================

Nothing is imported here: import the module you need (``from gtsam_ip.robot.ik import make_ik``).
"""
