base: lab
name: mixed-grey
description: >
  Three objects textured exactly like the grey belt (same texture statistics and tint): a
  220x140x70 mm box, a fish-like body 200 mm long (50 mm wide, 40 mm high) and the
  190x190x140 mm pyramid, each yawed, one behind the other along the belt. A colour model
  cannot find them; the parallax must.
frames: 60
belt:
  texture: {kind: noise, feature_mm: 2.0, contrast: 0.16, mean: 0.5}
  tint: [0.8, 0.8, 0.8]
objects:
  - kind: box
    size_mm: [220.0, 140.0, 70.0]
    position_mm: [-330.0, -60.0]
    yaw_deg: 20.0
    texture: {kind: noise, feature_mm: 2.0, contrast: 0.16, mean: 0.5}
    tint: [0.8, 0.8, 0.8]
  - kind: fish
    size_mm: [200.0, 50.0, 40.0]
    position_mm: [-600.0, 90.0]
    yaw_deg: -30.0
    texture: {kind: noise, feature_mm: 2.0, contrast: 0.16, mean: 0.5}
    tint: [0.8, 0.8, 0.8]
  - kind: pyramid
    size_mm: [190.0, 190.0, 140.0]
    position_mm: [-860.0, -10.0]
    yaw_deg: 35.0
    texture: {kind: noise, feature_mm: 2.0, contrast: 0.16, mean: 0.5}
    tint: [0.8, 0.8, 0.8]
