"""``BinocularConfig``: the tuning of a binocular run, checked when made; how
``run_binocular`` takes it (a config, or its fields by name over one) and how
``reconstruct_binocular`` checks the names. No clip is read here (the runs are in
``test_pipeline_binocular.py``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from motionstereo.errors import InputError
from motionstereo.io.product_list import PRODUCTS
from motionstereo.pipeline.run_binocular import (
    SEGMENTATIONS,
    BinocularConfig,
    _config,
    run_binocular,
)
from motionstereo.segment.belt_model import BeltModelSegmenter
from motionstereo.segment.threshold import ThresholdSegmenter


@pytest.mark.parametrize(("fields", "message"), [
    ({"preset": ""}, "preset must be a matcher preset's name"),
    ({"min_height_mm": float("nan")}, "min_height_mm must be a finite number, got nan"),
    ({"max_height_mm": "200"}, "max_height_mm must be a finite number, got '200'"),
    ({"time_offset_s": True}, "time_offset_s must be a finite number, got True"),
    ({"min_height_mm": 50.0, "max_height_mm": 50.0}, r"min_height_mm \(50.0\) must be below "
     r"max_height_mm \(50.0\)"),
    ({"belt_speed_mm_s": 0.0}, "belt_speed_mm_s must be > 0 mm/s, got 0.0"),
    ({"belt_speed_mm_s": float("inf")}, "belt_speed_mm_s must be a finite number"),
    ({"stride": 0}, "stride must be an integer >= 1, got 0"),
    ({"stride": 2.0}, "stride must be an integer >= 1, got 2.0"),
    ({"max_pairs": 0}, "max_pairs must be an integer >= 1 or None, got 0"),
    ({"workers": False}, "workers must be an integer >= 1 or None, got False"),
    ({"write_clouds": "no"}, "write_clouds must be True or False, got 'no'"),
    ({"allow_other_camera": 1}, "allow_other_camera must be True or False, got 1"),
    ({"clouds": "some"}, "clouds must be one of"),
    ({"clouds": "objects", "write_clouds": False}, "contradicts clouds='objects'"),
    ({"products": "heights,volume"}, "unknown product.*'volume'"),
    ({"products": ["heights"], "clouds": "objects"}, "--clouds objects contradicts --products"),
    ({"segmentation": "masks"}, "segmentation 'masks' reads masks of the aligned monocular "
     "frames; a binocular run's products are on the rectified left grid"),
    ({"segmentation": "thresh"}, r"unknown segmentation 'thresh'; choose one of auto, "
     r"threshold, belt-model, onnx, none"),
    ({"segmentation": 3}, "segmentation must be one of .* or a segmenter"),
    ({"segmentation": "onnx"}, r"segmentation 'onnx' needs onnx_model \(--onnx-model FILE\)"),
    ({"onnx_model": "m.onnx"}, r"onnx_model \(--onnx-model\) is read by segmentation 'onnx' "
     "only, not 'auto'"),
])
def test_a_bad_setting_is_refused_naming_it(fields: dict, message: str) -> None:
    with pytest.raises(InputError, match=message):
        BinocularConfig(**fields)


def test_the_defaults_and_what_they_resolve_to() -> None:
    config = BinocularConfig()
    assert (config.preset, config.min_height_mm, config.max_height_mm) == ("default", -15.0,
                                                                           200.0)
    assert config.cloud_mode == "all" and config.written_products == PRODUCTS
    assert isinstance(config.segmenter(None), ThresholdSegmenter)  # "auto"
    # products as a list (or any iterable) are kept as a tuple: the config stays hashable
    listed = BinocularConfig(products=iter(["clouds", "heights"]))
    assert listed.products == ("clouds", "heights") and hash(listed) == hash(
        BinocularConfig(products=("clouds", "heights")))
    assert listed.written_products == ("heights", "clouds")  # in PRODUCTS order
    # leaving the clouds out of the products is the cloud mode "none", and the reverse
    assert BinocularConfig(products="heights").cloud_mode == "none"
    assert BinocularConfig(write_clouds=False).written_products == tuple(
        p for p in PRODUCTS if p != "clouds")


def test_segmentation_by_name_or_as_a_segmenter() -> None:
    assert set(SEGMENTATIONS) == {"auto", "threshold", "belt-model", "onnx", "none"}
    assert BinocularConfig(segmentation="none").segmenter(None) is None
    assert BinocularConfig(segmentation=None).segmenter(None) is None
    assert isinstance(BinocularConfig(segmentation="belt-model").segmenter(None),
                      BeltModelSegmenter)
    own = ThresholdSegmenter(color_order="bgr")
    assert BinocularConfig(segmentation=own).segmenter(None) is own
    with pytest.raises(InputError, match="no such ONNX model file"):  # named, not ignored
        BinocularConfig(segmentation="onnx", onnx_model="/nonexistent/m.onnx").segmenter(None)


def test_frozen_and_keyword_only() -> None:
    config = BinocularConfig(max_pairs=3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.max_pairs = 4  # type: ignore[misc]
    with pytest.raises(TypeError):
        BinocularConfig("default")  # type: ignore[misc]


def test_run_binocular_takes_fields_by_name_over_a_config(tmp_path: Path) -> None:
    base = BinocularConfig(max_pairs=3, workers=1)
    assert _config(base, {}) is base
    assert _config(None, {}) == BinocularConfig()
    assert _config(base, {"max_pairs": 5}) == BinocularConfig(max_pairs=5, workers=1)
    with pytest.raises(InputError, match="max_pairs must be an integer"):  # checked too
        _config(base, {"max_pairs": -1})
    # an unknown name is refused before anything is read or written
    with pytest.raises(InputError, match=r"unknown setting\(s\) 'strid' of run_binocular; "
                       r"BinocularConfig's fields are preset, .*stride"):
        run_binocular(tmp_path / "l.mp4", tmp_path / "r.mp4", None, None, tmp_path / "out",
                      strid=2)
    assert not (tmp_path / "out").exists()


def test_reconstruct_binocular_checks_the_names_against_the_config(tmp_path: Path) -> None:
    import motionstereo

    with pytest.raises(InputError, match=r"'segmentaton' \(did you mean 'segmentation'\?\)"):
        motionstereo.reconstruct_binocular(tmp_path / "l.mp4", tmp_path / "r.mp4",
                                           rig="rig.yaml", belt="belt.yaml",
                                           segmentaton="none")
