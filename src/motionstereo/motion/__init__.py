"""Belt motion in aligned belt images (the belt moves along +u).

* :class:`~motionstereo.motion.measure.BeltMotion`: streaming travel per frame (markers,
  SIFT + FLANN keypoints with a dense cross-check, dense and object fallbacks);
* :class:`~motionstereo.motion.keypoints.KeypointTravelEstimator`,
  :class:`~motionstereo.motion.phase.PhaseTravelEstimator`,
  :mod:`~motionstereo.motion.markers`: the estimators, each returning a
  :class:`~motionstereo.motion.estimate.TravelEstimate` (failures are values);
* :class:`~motionstereo.motion.tracker.BeltTracker`: Kalman filter on belt position and speed
  with stop/restart handling and an RTS smoother;
* :func:`~motionstereo.motion.loop.measure_clip`: the belt-motion loop over a clip's
  ``(t_s, frame)`` items (align, label map, observe, measure, tracker, odometry), one
  :class:`~motionstereo.motion.loop.MotionRecord` per frame.

Frame timing (dropped frames, frame interval) is in :mod:`motionstereo.video.timing`, the
rolling-shutter model in :mod:`motionstereo.belt.rolling_shutter`.
"""

from motionstereo.motion.estimate import TravelEstimate
from motionstereo.motion.keypoints import KeypointTravelEstimator
from motionstereo.motion.loop import MotionRecord, measure_clip
from motionstereo.motion.markers import MarkerBeltLocator, MarkerDetector, travel_from_markers
from motionstereo.motion.measure import BeltMotion
from motionstereo.motion.phase import PhaseTravelEstimator
from motionstereo.motion.tracker import BeltState, BeltTracker

__all__ = [
    "BeltMotion",
    "BeltState",
    "BeltTracker",
    "KeypointTravelEstimator",
    "MarkerBeltLocator",
    "MarkerDetector",
    "MotionRecord",
    "PhaseTravelEstimator",
    "TravelEstimate",
    "measure_clip",
    "travel_from_markers",
]
