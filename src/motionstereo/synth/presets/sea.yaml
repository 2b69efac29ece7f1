name: sea
description: >
  Remote Electronic Monitoring camera on a fishing vessel: 1290 mm above a near-white,
  low-texture belt, wide-angle lens with strong barrel distortion, rolling shutter, fish
  150-450 mm long entering and leaving the view (two of them touching), belt speed varying
  and stopping; the recorder drops frames and rewrites timestamps to a nominal 25 fps; H.264
  at moderate quality.
frames: 100
camera:
  image_size: [1280, 720]
  focal_px: [560.0, 560.0]
  principal_point_px: [646.0, 352.0]
  distortion: [-0.18, 0.03, 0.0008, -0.0006, 0.0]
  height_mm: 1290.0
  tilt_deg: [6.0, 4.0]
  belt_direction_deg: -3.0
  fps: 25.0
  exposure_s: 0.004
  line_time_s: 0.0000444
  motion_blur_samples: 3
  read_noise_dn: 1.8
  shot_noise_gain_dn: 0.08
  vignetting: 0.3
belt:
  width_mm: 900.0
  texture: {kind: plain, mean: 0.86, contrast: 0.012, feature_mm: 4.0}
  tint: [0.95, 0.96, 0.97]
  speed:
    profile: keyframes
    keyframes: [[0.0, 420.0], [0.8, 480.0], [1.5, 380.0], [1.8, 0.0], [2.5, 0.0],
                [2.9, 360.0], [4.0, 440.0]]
surroundings: {mean: 0.3, contrast: 0.08, tint: [0.7, 0.72, 0.75]}
objects:
  - {kind: fish, size_mm: [420.0], position_mm: [-300.0, 120.0], yaw_deg: 8.0,
     tint: [0.55, 0.6, 0.62], specular: 0.35, shininess: 60.0,
     texture: {kind: noise, feature_mm: 4.0, contrast: 0.12, mean: 0.6}}
  - {kind: fish, size_mm: [260.0], position_mm: [-520.0, -180.0], yaw_deg: 175.0,
     tint: [0.7, 0.55, 0.45], specular: 0.3, shininess: 50.0,
     texture: {kind: noise, feature_mm: 3.0, contrast: 0.15, mean: 0.55}}
  - {kind: fish, size_mm: [300.0], position_mm: [-1100.0, 60.0], yaw_deg: -20.0,
     tint: [0.5, 0.55, 0.5], specular: 0.35, shininess: 60.0,
     texture: {kind: noise, feature_mm: 3.0, contrast: 0.12, mean: 0.55}}
  - {kind: fish, size_mm: [300.0], position_mm: [-1100.0, -17.0], yaw_deg: -20.0,
     tint: [0.6, 0.55, 0.5], specular: 0.35, shininess: 60.0,
     texture: {kind: noise, feature_mm: 3.0, contrast: 0.12, mean: 0.55}}
  - {kind: fish, size_mm: [160.0], position_mm: [-1500.0, 250.0], yaw_deg: 95.0,
     tint: [0.8, 0.6, 0.5], specular: 0.25, shininess: 40.0,
     texture: {kind: noise, feature_mm: 2.5, contrast: 0.15, mean: 0.55}}
  - {kind: fish, size_mm: [450.0], position_mm: [-1750.0, -150.0], yaw_deg: 185.0,
     tint: [0.45, 0.5, 0.55], specular: 0.4, shininess: 70.0,
     texture: {kind: noise, feature_mm: 4.0, contrast: 0.1, mean: 0.6}}
recorder:
  nominal_fps: 25.0
  drop_probability: 0.06
  max_burst: 2
  rewrite_timestamps: true
  crf: 28
  preset: fast
