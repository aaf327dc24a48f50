# The dense stage on open3d's tensor RGB-D odometry (photometric + depth difference, 'hybrid')
# instead of the project's own photo_plane alignment: the dense settings before photo_plane, kept
# for comparisons. Measured (docs/benchmarks.md): on the real TUM piece 4.54 mm / 0.295 deg
# against photo_plane's 2.12 / 0.229, on the room seen at 2-3 m 1.38 mm against 0.176.
#
#   gtsam-ip run SEQUENCE --out DIR --config datasets/configs/dense_open3d.yaml
registration:
  dense_method: hybrid
  dense_levels: 1
  dense_sigma_m: 0.0003
  dense_rescue: false
  dense_depth_edge_sigmas: 0.0
