base: sea
name: sea-fisheye
description: The sea scene through a fisheye (equidistant model) lens.
camera:
  model: fisheye
  focal_px: [560.0, 560.0]
  distortion: [0.04, -0.015, 0.003, -0.0006]
