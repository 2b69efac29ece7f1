"""Foreground from an ONNX segmentation model the user supplies (run with ONNX Runtime).

Two kinds of model are understood (``output_kind="auto"`` tells them apart):

* **instance** models such as an exported torchvision Mask R-CNN: input float32 ``(3, H, W)``
  or ``(1, 3, H, W)`` in 0..1; outputs ``boxes (N, 4)``, ``labels (N,)``, ``scores (N,)`` and
  ``masks (N, 1, H, W)`` (probabilities). Outputs are found by name (``masks``, ``scores``,
  ``labels``) or else by shape (an ``(N, 1, H, W)`` or ``(N, H, W)`` float output plus a float
  ``(N,)`` one). Detections scoring at least ``score_threshold`` (and of a class in
  ``classes``, if given) are kept; a pixel is an object where a kept mask's probability is at
  least ``mask_threshold``. The instance image (higher scores win overlaps) is left in
  ``last_labels`` for the tracker.
* **semantic** models with one probability output ``(1, 1, H, W)``, ``(1, H, W)`` or ``(H, W)``
  (foreground where ``>= mask_threshold``; ``logits=True`` applies a sigmoid first), or class
  scores ``(1, C, H, W)`` with ``C > 1`` (foreground where the arg-max is not
  ``background_class``).

A model with a fixed input size gets the frame resized to it and its outputs resized back.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.segment.base import (
    check_color_order,
    check_frame,
    check_number,
    finish_mask,
)

OUTPUT_KINDS = ("auto", "instance", "semantic")


class OnnxSegmenter:
    """ONNX Runtime segmentation.

    Args:
        model_path: the ``.onnx`` file.
        color_order: channel order of the frames given to :meth:`segment`.
        model_color_order: channel order the model expects.
        score_threshold: lowest detection score kept (instance models).
        mask_threshold: probability at which a pixel is foreground.
        classes: class labels kept (instance models; ``None`` = all).
        output_kind: ``"auto"``, ``"instance"`` or ``"semantic"``.
        logits: the semantic output is a logit (apply a sigmoid).
        background_class: the background channel of a multi-class semantic output.
        mean: per-channel mean subtracted after scaling to 0..1 (``None`` = none).
        std: per-channel divisor after the mean (``None`` = none).
        fill: fill holes in the foreground.
        min_area_px: components smaller than this are dropped.
        margin_px: radius of the final conservative dilation.
        providers: ONNX Runtime execution providers (``None`` = the CPU).
    """

    #: whether :meth:`segment` uses ``travel_px`` (if not, frames may be segmented ahead)
    uses_travel = False

    def __init__(
        self,
        model_path: str | Path,
        *,
        color_order: str = "rgb",
        model_color_order: str = "rgb",
        score_threshold: float = 0.5,
        mask_threshold: float = 0.5,
        classes: Sequence[int] | None = None,
        output_kind: str = "auto",
        logits: bool = False,
        background_class: int = 0,
        mean: Sequence[float] | None = None,
        std: Sequence[float] | None = None,
        fill: bool = True,
        min_area_px: int = 0,
        margin_px: int = 3,
        providers: Sequence[str] | None = None,
    ) -> None:
        self.model_path = Path(model_path)
        self.color_order = check_color_order(color_order)
        self.model_color_order = check_color_order(model_color_order)
        self.score_threshold = float(
            check_number(score_threshold, "score_threshold", minimum=0, maximum=1)
        )
        self.mask_threshold = float(check_number(mask_threshold, "mask_threshold"))
        self.classes = None if classes is None else {int(c) for c in classes}
        if output_kind not in OUTPUT_KINDS:
            raise InputError(
                f"output_kind must be one of {', '.join(OUTPUT_KINDS)}, got {output_kind!r}",
                "segmenter",
            )
        self.output_kind = output_kind
        self.logits = bool(logits)
        self.background_class = int(background_class)
        self.mean = None if mean is None else np.asarray(mean, np.float32).reshape(3)
        self.std = None if std is None else np.asarray(std, np.float32).reshape(3)
        if self.std is not None and not (self.std > 0).all():
            raise InputError("std must be positive", "segmenter")
        self.fill = bool(fill)
        self.min_area_px = int(check_number(min_area_px, "min_area_px", minimum=0, integer=True))
        self.margin_px = int(check_number(margin_px, "margin_px", minimum=0, integer=True))
        self.last_labels: np.ndarray | None = None
        self.last_scores: np.ndarray | None = None

        try:
            ort = importlib.import_module("onnxruntime")
        except ImportError as exc:
            raise InputError(
                "onnxruntime is not installed (pip install onnxruntime)", "onnx segmenter"
            ) from exc
        if not self.model_path.is_file():
            raise InputError("no such ONNX model file", self.model_path)
        try:
            options = ort.SessionOptions()
            options.log_severity_level = 3
            self.session: Any = ort.InferenceSession(
                str(self.model_path),
                sess_options=options,
                providers=list(providers) if providers else ["CPUExecutionProvider"],
            )
        except Exception as exc:  # onnxruntime raises its own exception types
            raise InputError(f"cannot load the ONNX model: {exc}", self.model_path) from exc
        inputs = self.session.get_inputs()
        if len(inputs) != 1:
            raise InputError(
                f"expected a model with one image input, it has {len(inputs)}", self.model_path
            )
        self._input = inputs[0]
        shape = list(self._input.shape)
        if len(shape) not in (3, 4):
            raise InputError(
                f"model input must be (3, H, W) or (1, 3, H, W), got {shape}", self.model_path
            )
        self._rank = len(shape)
        hw = shape[-2:]
        self._fixed_hw = tuple(hw) if all(isinstance(d, int) and d > 0 for d in hw) else None
        self._uint8_input = "uint8" in str(self._input.type)
        self._output_names = [o.name for o in self.session.get_outputs()]

    def reset(self) -> None:
        """Nothing is carried between frames."""
        self.last_labels = None
        self.last_scores = None

    def segment(
        self, frame: np.ndarray, *, frame_index: int, travel_px: float | None = None
    ) -> np.ndarray:
        """Foreground mask from the model (see :meth:`Segmenter.segment`; ``travel_px`` unused).

        Returns:
            ``(H, W)`` bool mask.
        """
        image = check_frame(frame)
        h, w = image.shape[:2]
        outputs = self._run(image)
        fg, labels, scores = self._interpret(outputs, h, w)
        core = finish_mask(fg, holes=self.fill, min_area_px=self.min_area_px)
        self.last_labels = None if labels is None else np.where(core, labels, 0).astype(np.int32)
        self.last_scores = scores
        return finish_mask(core, holes=False, margin_px=self.margin_px)

    # ------------------------------------------------------------------ internals
    def _run(self, image: np.ndarray) -> dict[str, np.ndarray]:
        if self.color_order != self.model_color_order:
            image = image[:, :, ::-1]
        if self._fixed_hw is not None:
            mh, mw = self._fixed_hw
            image = cv2.resize(image, (mw, mh), interpolation=cv2.INTER_AREA)
        if self._uint8_input:
            x = np.ascontiguousarray(image.transpose(2, 0, 1))
        else:
            x = image.astype(np.float32) * np.float32(1.0 / 255.0)
            if self.mean is not None:
                x -= self.mean
            if self.std is not None:
                x /= self.std
            x = np.ascontiguousarray(x.transpose(2, 0, 1))
        if self._rank == 4:
            x = x[None]
        try:
            values = self.session.run(None, {self._input.name: x})
        except Exception as exc:
            raise InputError(f"the ONNX model failed to run: {exc}", self.model_path) from exc
        return {n: np.asarray(v) for n, v in zip(self._output_names, values, strict=True)}

    def _interpret(
        self, outputs: dict[str, np.ndarray], h: int, w: int
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        kind = self.output_kind
        inst = self._find_instance_outputs(outputs) if kind != "semantic" else None
        if kind == "instance" and inst is None:
            raise InputError(
                "no instance outputs (masks (N,1,H,W) and scores (N,)) in the model's outputs "
                + ", ".join(f"{k}{list(v.shape)}" for k, v in outputs.items()),
                self.model_path,
            )
        if inst is not None:
            return self._instances(*inst, h, w)
        return self._semantic(next(iter(outputs.values())), h, w), None, None

    def _find_instance_outputs(
        self, outputs: dict[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | None:
        by_name = {k.lower(): v for k, v in outputs.items()}
        masks = by_name.get("masks")
        scores = by_name.get("scores")
        labels = by_name.get("labels")
        if masks is None or scores is None:
            masks = scores = labels = None
            if len(outputs) < 2:
                return None
            for v in outputs.values():
                is_mask = (v.ndim == 4 and v.shape[1] == 1) or v.ndim == 3
                if masks is None and is_mask and np.issubdtype(v.dtype, np.floating):
                    masks = v
            if masks is None:
                return None
            n = masks.shape[0]
            for v in outputs.values():
                if v.ndim == 1 and v.shape[0] == n:
                    if np.issubdtype(v.dtype, np.floating) and scores is None:
                        scores = v
                    elif np.issubdtype(v.dtype, np.integer) and labels is None:
                        labels = v
            if scores is None:
                return None
        if masks.ndim == 4:
            masks = masks[:, 0]
        if masks.ndim != 3 or scores.ndim != 1 or len(scores) != len(masks):
            raise InputError(
                f"instance outputs do not agree: masks {list(masks.shape)}, scores "
                f"{list(scores.shape)}",
                self.model_path,
            )
        return masks, scores, labels

    def _resize(self, prob: np.ndarray, h: int, w: int) -> np.ndarray:
        prob = prob.astype(np.float32)
        if prob.shape != (h, w):
            prob = cv2.resize(prob, (w, h), interpolation=cv2.INTER_LINEAR)
        return prob

    def _instances(
        self, masks: np.ndarray, scores: np.ndarray, labels: np.ndarray | None, h: int, w: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        keep = scores.astype(np.float64) >= self.score_threshold
        if self.classes is not None and labels is not None:
            keep &= np.isin(labels.astype(np.int64), list(self.classes))
        order = [i for i in np.argsort(-scores, kind="stable") if keep[i]]
        label_img = np.zeros((h, w), np.int32)
        best = np.full((h, w), -np.inf, np.float32)
        for rank, i in enumerate(order, start=1):
            prob = self._resize(masks[i], h, w)
            sel = (prob >= self.mask_threshold) & (prob > best)
            label_img[sel] = rank
            best[sel] = prob[sel]
        return label_img > 0, label_img, scores[order].astype(np.float32)

    def _semantic(self, out: np.ndarray, h: int, w: int) -> np.ndarray:
        arr = out
        if arr.ndim == 4 and arr.shape[0] == 1:
            arr = arr[0]  # (C, H, W)
        if arr.ndim == 3:  # (C, H, W) class scores
            if arr.shape[0] == 1:
                arr = arr[0]
            else:
                if not 0 <= self.background_class < arr.shape[0]:
                    raise InputError(
                        f"background_class {self.background_class} not among the model's "
                        f"{arr.shape[0]} classes",
                        self.model_path,
                    )
                scores = np.stack([self._resize(c, h, w) for c in arr])
                return scores.argmax(axis=0) != self.background_class
        if arr.ndim != 2:
            raise InputError(
                f"cannot read a mask from the model output of shape {list(out.shape)}; expected "
                "(1,1,H,W), (1,H,W), (1,C,H,W) or instance outputs",
                self.model_path,
            )
        prob = arr.astype(np.float32)
        if self.logits:
            prob = 1.0 / (1.0 + np.exp(-prob))
        return self._resize(prob, h, w) >= self.mask_threshold
