"""Foreground segmentation of aligned belt frames behind one interface, and instance tracking.

Typical use::

    from motionstereo.segment import make_segmenter, InstanceTracker
    seg = make_segmenter("threshold", margin_px=3)
    tracker = InstanceTracker()
    mask = seg.segment(aligned, frame_index=k, travel_px=dx)      # (H, W) bool, True = object
    labels, infos = tracker.update(mask, travel_px=dx, instance_labels=seg.last_labels)
"""

from motionstereo.segment.base import SEGMENTER_NAMES, NoSegmenter, Segmenter, make_segmenter
from motionstereo.segment.belt_model import BeltModelSegmenter
from motionstereo.segment.external import ExternalMaskSegmenter
from motionstereo.segment.onnx import OnnxSegmenter
from motionstereo.segment.threshold import BeltAppearance, ThresholdSegmenter
from motionstereo.segment.tracking import InstanceInfo, InstanceTracker

__all__ = [
    "SEGMENTER_NAMES",
    "BeltAppearance",
    "BeltModelSegmenter",
    "ExternalMaskSegmenter",
    "InstanceInfo",
    "InstanceTracker",
    "NoSegmenter",
    "OnnxSegmenter",
    "Segmenter",
    "ThresholdSegmenter",
    "make_segmenter",
]
