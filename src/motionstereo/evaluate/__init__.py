"""Evaluation against ground truth: Middlebury stereo metrics (:mod:`.middlebury`), ..."""
