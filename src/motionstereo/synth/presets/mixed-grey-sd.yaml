base: mixed-grey
name: mixed-grey-sd
description: mixed-grey at standard definition (640x360).
camera:
  image_size: [640, 360]
  focal_px: [500.0, 500.0]
  principal_point_px: [320.9, 178.65]
