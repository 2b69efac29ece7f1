base: lab
name: binocular
description: >
  The lab scene seen by two synchronised cameras 62 mm apart along the left camera's x axis
  (set binocular.right_time_offset_s to model unsynchronised USB stereo cameras).
binocular: {baseline_mm: 62.0, right_time_offset_s: 0.0}
