# Scenes seen mostly beyond 2 m (a room, a shelf across the lab): dense alignment on depth
# only, trusted over the sparse pose. Measured in docs/benchmarks.md: on a simulated room at
# 2-3 m it beats open3d's hybrid odometry (0.29 against 0.31 mm) where the defaults have 4x
# its error; on real Kinect frames at 1-2 m its rotation error is 1.3x the defaults'.
#   gtsam-ip run SEQUENCE --out DIR --config datasets/configs/far_scenes.yaml
registration:
  dense_method: point_to_plane
  dense_sigma_m: 0.00003
  dense_depth_edge_sigmas: 6
frontend:
  # Depth-scaled cluster linking, so that far surfaces stay whole segments.
  cluster_spacing_factor: 2.0
  cluster_noise_sigmas: 3.0
