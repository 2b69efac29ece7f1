name: chessboard-intrinsics
description: >
  A 9x6 (inner corners), 25 mm chessboard held at 20 poses spread over the image, including
  its corners, and over tilts up to 35 degrees, for camera calibration.
frames: 20
camera:
  image_size: [1280, 720]
  focal_px: [1000.0, 1000.0]
  principal_point_px: [642.3, 357.8]
  distortion: [-0.12, 0.08, 0.0005, -0.0004, -0.02]
  height_mm: 2000.0
  exposure_s: 0.0
  supersample: 2
  read_noise_dn: 0.8
  vignetting: 0.1
belt:
  speed: {profile: constant, speed_mm_s: 0.0}
objects:
  - {kind: board, inner_corners: [9, 6], square_mm: 25.0, poses: auto}
recorder: {crf: 10}
