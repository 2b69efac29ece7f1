"""ONNX segmenter with tiny models exported here (colour-channel thresholds as "networks")."""

from __future__ import annotations

import importlib
import warnings

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.segment import OnnxSegmenter, make_segmenter
from tests.helpers.segment_truth import iou, recall

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")  # torch.onnx.export writes the file with it


class Semantic(torch.nn.Module):
    """(1, 3, H, W) in 0..1 -> (1, 1, H, W) probability that red beats blue (beige vs blue)."""

    def forward(self, x):
        return torch.sigmoid((x[:, 0:1] - x[:, 2:3]) * 100.0)


class Logits3(torch.nn.Module):
    """(1, 3, H, W) -> (1, H, W) logits."""

    def forward(self, x):
        return (x[:, 0] - x[:, 2]) * 100.0


class TwoClass(torch.nn.Module):
    """(1, 3, H, W) -> (1, 2, H, W) class scores: 0 = belt (blue), 1 = object (red)."""

    def forward(self, x):
        d = x[:, 0:1] - x[:, 2:3]
        return torch.cat([-d, d], dim=1)


class MaskRCNNLike(torch.nn.Module):
    """torchvision Mask R-CNN's interface: (3, H, W) -> boxes, labels, scores, masks."""

    def forward(self, x):
        red = torch.sigmoid((x[0:1] - x[2:3]) * 100.0)
        blue = torch.sigmoid((x[2:3] - x[0:1]) * 100.0)
        whole = torch.ones_like(red)
        masks = torch.stack([red, blue, whole])  # (3, 1, H, W)
        boxes = torch.zeros(3, 4) + x.mean()
        labels = torch.tensor([1, 1, 5], dtype=torch.int64)
        scores = torch.tensor([0.9, 0.3, 0.95])
        return boxes, labels, scores, masks


def export(module, path, *, rank=4, outputs=("out",), fixed=None):
    shape = (1, 3, 32, 48) if rank == 4 else (3, 32, 48)
    if fixed is not None:
        shape = (*shape[:-2], *fixed)
    dyn = None
    if fixed is None:
        dyn = {"image": {rank - 2: "h", rank - 1: "w"}}
        if outputs == ("out",):
            dyn["out"] = {}
    with warnings.catch_warnings():  # the TorchScript exporter's deprecation and tracer notes
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module,
            (torch.rand(shape),),
            str(path),
            dynamo=False,
            input_names=["image"],
            output_names=list(outputs),
            dynamic_axes=dyn,
        )
    return path


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    d = tmp_path_factory.mktemp("onnx")
    return {
        "semantic": export(Semantic(), d / "semantic.onnx"),
        "logits": export(Logits3(), d / "logits.onnx"),
        "two_class": export(TwoClass(), d / "two_class.onnx"),
        "fixed": export(Semantic(), d / "fixed.onnx", fixed=(96, 192)),
        "maskrcnn": export(
            MaskRCNNLike(),
            d / "maskrcnn.onnx",
            rank=3,
            outputs=("boxes", "labels", "scores", "masks"),
        ),
    }


def test_semantic_models(models, lab_clip):
    fr = lab_clip[0]
    for name, extra in [("semantic", {}), ("logits", {"logits": True}), ("two_class", {})]:
        seg = make_segmenter("onnx", model_path=models[name], margin_px=0, **extra)
        mask = seg.segment(fr.image, frame_index=fr.index)
        assert mask.shape == fr.ids.shape
        assert iou(mask, fr.objects) > 0.9, name
        assert seg.last_labels is None
    # the same model fed BGR frames with the order declared
    bgr = OnnxSegmenter(models["semantic"], color_order="bgr", margin_px=0)
    mask = bgr.segment(np.ascontiguousarray(fr.image[:, :, ::-1]), frame_index=0)
    assert iou(mask, fr.objects) > 0.9
    safe = OnnxSegmenter(models["semantic"], margin_px=3).segment(fr.image, frame_index=0)
    assert recall(safe, fr.objects) > 0.999


def test_fixed_input_size_is_resized(models, lab_clip):
    fr = lab_clip[1]
    mask = OnnxSegmenter(models["fixed"], margin_px=0).segment(fr.image, frame_index=0)
    assert mask.shape == fr.ids.shape
    assert iou(mask, fr.objects) > 0.8


def test_instance_model(models, lab_clip):
    fr = lab_clip[2]
    # class 5 (the whole frame) excluded, the low-score "belt" detection dropped
    seg = OnnxSegmenter(models["maskrcnn"], classes=[1], margin_px=0)
    mask = seg.segment(fr.image, frame_index=0)
    assert iou(mask, fr.objects) > 0.9
    assert seg.last_labels is not None and set(np.unique(seg.last_labels)) == {0, 1}
    np.testing.assert_allclose(seg.last_scores, [0.9])
    # all classes: the whole-frame detection (highest score) wins every pixel
    everything = OnnxSegmenter(models["maskrcnn"], margin_px=0)
    assert everything.segment(fr.image, frame_index=0).all()
    assert (everything.last_labels == 1).all()
    # a low score threshold keeps the "belt" detection too: pyramid + belt = everything
    low = OnnxSegmenter(models["maskrcnn"], classes=[1], score_threshold=0.2, margin_px=0)
    assert low.segment(fr.image, frame_index=0).mean() > 0.99
    assert set(np.unique(low.last_labels)) == {1, 2}
    with pytest.raises(InputError, match="instance"):
        OnnxSegmenter(models["semantic"], output_kind="instance").segment(fr.image, frame_index=0)


def test_missing_model_and_runtime(tmp_path, monkeypatch, models):
    with pytest.raises(InputError, match="no such ONNX model"):
        OnnxSegmenter(tmp_path / "absent.onnx")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"garbage")
    with pytest.raises(InputError, match=r"bad\.onnx"):
        OnnxSegmenter(bad)
    with pytest.raises(InputError):
        OnnxSegmenter(models["semantic"], output_kind="panoptic")
    with pytest.raises(InputError):
        OnnxSegmenter(models["semantic"], score_threshold=1.5)

    real = importlib.import_module

    def no_ort(name, *args, **kwargs):
        if name == "onnxruntime":
            raise ImportError("no onnxruntime")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(importlib, "import_module", no_ort)
    with pytest.raises(InputError, match="onnxruntime is not installed"):
        OnnxSegmenter(models["semantic"])
