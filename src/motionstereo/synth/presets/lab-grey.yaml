base: lab
name: lab-grey
description: >
  The lab rig with a grey textured pyramid on a grey textured belt: object and belt share
  the same texture statistics (mean, contrast, feature size) and the same grey tint, so no
  colour model can part them. Only the parallax can (grey fish on a worn grey belt,
  cardboard on a brown belt, mussels on a dark belt).
belt:
  texture: {kind: noise, feature_mm: 2.0, contrast: 0.16, mean: 0.5}
  tint: [0.8, 0.8, 0.8]
objects:
  - kind: pyramid
    size_mm: [190.0, 190.0, 140.0]
    position_mm: [-496.0, 10.0]
    yaw_deg: 0.0
    texture: {kind: noise, feature_mm: 2.0, contrast: 0.16, mean: 0.5}
    tint: [0.8, 0.8, 0.8]
