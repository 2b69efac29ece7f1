base: chessboard-intrinsics
name: chessboard-intrinsics-fisheye
description: The calibration board seen through a fisheye (equidistant) lens.
camera:
  model: fisheye
  focal_px: [520.0, 520.0]
  distortion: [0.05, -0.02, 0.004, -0.001]
