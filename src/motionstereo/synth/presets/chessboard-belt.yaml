base: lab
name: chessboard-belt
description: >
  A 9x6 (inner corners), 25 mm chessboard lying flat on the moving belt of the lab rig, for
  the belt geometry (homography, scale, distance, travel direction).
belt:
  chessboard: {inner_corners: [9, 6], square_mm: 25.0, position_mm: [-496.0, 0.0], yaw_deg: 0.0}
objects: []
camera:
  supersample: 2
  motion_blur_samples: 1
