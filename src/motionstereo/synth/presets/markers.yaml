base: lab
name: markers
description: >
  The lab rig over a plain belt with ArUco markers (DICT_4X4_100, 40 mm) fixed along both
  belt edges every 120 mm; nothing to track between them.
belt:
  texture: {kind: plain, mean: 0.82, contrast: 0.01, feature_mm: 4.0}
  tint: [0.95, 0.95, 0.95]
  markers: {dictionary: DICT_4X4_100, size_mm: 40.0, spacing_mm: 120.0, inset_mm: 32.0}
