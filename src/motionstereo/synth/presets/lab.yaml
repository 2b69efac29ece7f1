name: lab
description: >
  The published reference rig: camera 750 mm above a textured belt, 1280x720 at 30 fps,
  slightly tilted, global shutter; a 190x190x140 mm calibration pentahedron (square pyramid)
  printed with a pseudo-random pattern crosses the optical centre at mid-clip; 620 mm/s of
  belt speed makes the 62 mm reference baseline exactly 3 frames of travel.
frames: 48
camera:
  image_size: [1280, 720]
  focal_px: [1000.0, 1000.0]
  principal_point_px: [642.3, 357.8]
  distortion: [-0.08, 0.05, 0.0004, -0.0003, 0.0]
  height_mm: 750.0
  tilt_deg: [3.0, -2.0]
  belt_direction_deg: 0.8
  fps: 30.0
  exposure_s: 0.0015
  motion_blur_samples: 3
belt:
  width_mm: 440.0
  texture: {kind: noise, feature_mm: 2.0, contrast: 0.16, mean: 0.5}
  speed: {profile: constant, speed_mm_s: 620.0}
objects:
  - kind: pyramid
    size_mm: [190.0, 190.0, 140.0]
    position_mm: [-496.0, 10.0]
    yaw_deg: 0.0
    texture: {kind: noise, feature_mm: 2.0, contrast: 0.26, mean: 0.6}
    tint: [0.95, 0.92, 0.85]
recorder: {crf: 14}
