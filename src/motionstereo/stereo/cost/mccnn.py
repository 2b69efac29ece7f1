"""MC-CNN learned matching cost (Zbontar & LeCun, JMLR 2016), on CPU or CUDA.

The networks and the Middlebury-trained weights come from the ``mccnn`` wheel (CNES,
Apache-2.0). Only its self-contained model modules (``mc_cnn.model.mc_cnn_fast`` and
``mc_cnn.model.mc_cnn_accurate``, which import nothing but PyTorch and NumPy) and its weight
files are used: its inference engines and cost-volume kernels import ``json_checker`` and
``rasterio`` and its C++ kernel leaves the last columns NaN, so the cost volume is computed
here.

Two architectures:

* ``fast``: a 5-layer 3x3 convolutional tower (11x11 receptive field) gives each pixel a
  64-vector, L2-normalised; the cost is ``1 - cosine similarity`` in ``[0, 2]``, computed for the
  whole disparity range as batched matrix products (exact, every column finite).
* ``accurate``: a 112-channel tower and a learned similarity head (4 fully connected layers on
  the concatenated left/right vectors, sigmoid output ``s``); the cost is ``1 - s`` in ``[0, 1]``.
  The head's first layer is split into a left and a right projection so that the 224 -> 384
  product is done once per pixel rather than once per disparity. The shipped accurate weights
  put cost minima half a pixel too far (median +0.49..+0.63 px on four Middlebury scenes); the
  volume is resampled by that much (``disparity_bias``).

Backends for the fast network's features: PyTorch (CPU or CUDA), or ONNX Runtime with the int8
model that ships in ``mccnn`` (``mc_cnn_fast_int8_excl_01.onnx``). That model is a separately
trained network, not an export of the PyTorch weights; on the CPU it is about 3-5x faster and
slightly more accurate here, so ``backend="auto"`` (the preset's) picks it on CPU-only runs and
PyTorch on CUDA.

Images are converted to grey (0.299 R + 0.587 G + 0.114 B, as in training), normalised to zero
mean and unit standard deviation per image (as in training), and padded by 5 pixels (reflect)
so that the network's 11x11 window yields a feature at every pixel.

Features are computed once per image (:meth:`MCCNNCost.features`); a video pipeline passes a
frame's features to two consecutive pairs.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import os
import threading
import time
from dataclasses import dataclass, field
from importlib.resources import files
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from motionstereo.errors import InputError

if TYPE_CHECKING:  # pragma: no cover
    import torch

#: half the receptive field of both networks (5 valid 3x3 convolutions)
PAD = 5
ARCHITECTURES = ("fast", "accurate")
_WEIGHT_FILES = {
    "fast": "mc_cnn_fast_mb_weights.pt",
    "accurate": "mc_cnn_accurate_mb_weights.pt",
    # int8-quantised export of the fast network (first layers kept in float), shipped by mccnn
    "onnx_fast": "mc_cnn_fast_int8_excl_01.onnx",
}
#: measured disparity bias of the shipped accurate weights, pixels (see ``disparity_bias``)
ACCURATE_BIAS_PX = 0.5
_INSTALL_HINT = ("install it with: pip install 'motionstereo[mccnn]' (the README says how to take "
                 "torch's CPU build)")


# --------------------------------------------------------------------------------------------
# optional dependencies
# --------------------------------------------------------------------------------------------
def _require(module: str, package: str) -> Any:
    """Import ``module`` or raise an :class:`InputError` that names the missing ``package``."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise InputError(
            f"the MC-CNN matching cost needs the {package!r} package, which is not installed "
            f"({exc}); {_INSTALL_HINT}",
            source="mccnn",
        ) from exc


def _torch() -> Any:
    return _require("torch", "torch")


def weight_path(name: str) -> Any:
    """Path of one of the weight files that ship inside the ``mccnn`` wheel.

    Args:
        name: ``"fast"``, ``"accurate"`` (PyTorch state dicts) or ``"onnx_fast"``.

    Returns:
        A ``pathlib``-like traversable pointing into the installed package (no download).

    Raises:
        InputError: if ``mccnn`` is not installed or the file is missing from it.
    """
    if name not in _WEIGHT_FILES:
        raise InputError(f"unknown MC-CNN weights {name!r}; known: {', '.join(_WEIGHT_FILES)}")
    _require("mc_cnn", "mccnn")
    path = files("mc_cnn.weights").joinpath(_WEIGHT_FILES[name])
    if not path.is_file():
        raise InputError(f"the installed 'mccnn' package has no weight file {path}", "mccnn")
    return path


_MODEL_CACHE: dict[tuple[str, str], Any] = {}
_MODEL_LOCK = threading.Lock()


def load_network(architecture: str, device: str) -> Any:
    """The ``mccnn`` network of ``architecture`` with its Middlebury weights, in eval mode.

    Loaded once per (architecture, device) and shared by every :class:`MCCNNCost`.

    Args:
        architecture: ``"fast"`` or ``"accurate"``.
        device: a torch device string, e.g. ``"cpu"`` or ``"cuda"``.

    Returns:
        ``mc_cnn.model.mc_cnn_fast.FastMcCnn`` or
        ``mc_cnn.model.mc_cnn_accurate.AccMcCnnInfer`` on ``device``.
    """
    key = (architecture, device)
    with _MODEL_LOCK:
        if key in _MODEL_CACHE:
            return _MODEL_CACHE[key]
        torch = _torch()
        if architecture == "fast":
            net = _require("mc_cnn.model.mc_cnn_fast", "mccnn").FastMcCnn()
        elif architecture == "accurate":
            net = _require("mc_cnn.model.mc_cnn_accurate", "mccnn").AccMcCnnInfer()
        else:
            raise InputError(f"architecture must be one of {ARCHITECTURES}, got {architecture!r}")
        with weight_path(architecture).open("rb") as fh:
            state = torch.load(fh, map_location="cpu", weights_only=True)
        state_dict = state["model"] if isinstance(state, dict) and "model" in state else state
        state_dict = {k.removeprefix("module."): v for k, v in state_dict.items()}
        net.load_state_dict(state_dict, strict=True)
        net.eval().to(device)
        _MODEL_CACHE[key] = net
        return net


def resolve_device(device: str) -> str:
    """``"auto"`` -> ``"cuda"`` when PyTorch sees a CUDA device, else ``"cpu"``.

    Raises:
        InputError: for ``"cuda"`` without a CUDA device, or an unknown name.
    """
    torch = _torch()
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise InputError("device='cuda' but PyTorch sees no CUDA device", source="mccnn")
    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise InputError(f"device must be 'auto', 'cpu' or 'cuda', got {device!r}", "mccnn")
    return device


# --------------------------------------------------------------------------------------------
# image preparation
# --------------------------------------------------------------------------------------------
def normalized_gray(image: np.ndarray, *, channel_order: str = "bgr") -> np.ndarray:
    """Grey image normalised the way MC-CNN was trained: ``(g - mean(g)) / std(g)``.

    Args:
        image: ``(H, W)`` or ``(H, W, 3)`` uint8 (or float) image; colour in ``channel_order``.
        channel_order: ``"bgr"`` (OpenCV) or ``"rgb"``.

    Returns:
        ``(H, W)`` float32, zero mean, unit standard deviation (1 where the image is flat).
    """
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 3:
        w = (0.114, 0.587, 0.299) if channel_order == "bgr" else (0.299, 0.587, 0.114)
        gray = img[..., 0] * np.float32(w[0]) + img[..., 1] * np.float32(w[1])
        gray = gray + img[..., 2] * np.float32(w[2])
    elif img.ndim == 2:
        gray = img.astype(np.float32)
    else:
        raise InputError(f"image must be (H, W) or (H, W, 3), got shape {img.shape}", "mccnn")
    gray = gray.astype(np.float32, copy=False)
    std = float(gray.std())
    return ((gray - float(gray.mean())) / (std if std > 0 else 1.0)).astype(np.float32)


@dataclass(eq=False)
class MCCNNFeatures:
    """Per-image MC-CNN features.

    Attributes:
        data: ``torch.Tensor`` of shape ``(H, W, C)`` float32 on the cost's device; for the fast
            network the vectors are L2-normalised (``C = 64``), for the accurate one they are the
            tower's ReLU outputs (``C = 112``).
        gray: ``(H, W)`` float32 normalised grey image (zero mean, unit std): the image the
            network saw, and the one SGM's intensity-gradient rule should use.
        architecture: ``"fast"`` or ``"accurate"``.
        seconds: wall time spent computing these features.
    """

    data: Any
    gray: np.ndarray
    architecture: str
    seconds: float = 0.0
    shape: tuple[int, int] = field(init=False)

    def __post_init__(self) -> None:
        self.shape = (int(self.gray.shape[0]), int(self.gray.shape[1]))


# --------------------------------------------------------------------------------------------
# the cost
# --------------------------------------------------------------------------------------------
class MCCNNCost:
    """MC-CNN matching cost for the matcher's cost registry (name ``"mccnn"``).

    Args:
        architecture: ``"fast"`` (cosine of per-pixel features) or ``"accurate"`` (learned
            similarity head).
        device: ``"auto"`` (CUDA when present), ``"cpu"`` or ``"cuda"``.
        backend: ``"torch"``, ``"onnx"`` (ONNX Runtime for the fast network's features, using
            the int8 model shipped in ``mccnn`` -- a separately trained network, not a copy of
            the PyTorch weights; the cost volume is still computed with PyTorch) or ``"auto"``
            (``"onnx"`` for the fast network on the CPU when ``onnxruntime`` is installed,
            else ``"torch"``).
        num_threads: if given, ``torch.set_num_threads(num_threads)`` (process-wide).
        channel_order: colour order of 3-channel inputs, ``"bgr"`` (OpenCV) or ``"rgb"``.
        max_chunk_elements: upper bound on the floats held by one intermediate product while
            building the volume (memory knob; results do not depend on it).
        disparity_bias: systematic disparity error of the network, pixels, in ``(-1, 1)``; the
            volume is resampled along the disparity axis (linear interpolation,
            ``cost'(d) = cost(d + bias)``) so that its minima sit on the true disparity.
            None = the value measured for the shipped weights: 0 for ``fast``,
            :data:`ACCURATE_BIAS_PX` for ``accurate`` (its minima sit half a pixel too far).

    Attributes:
        feature_calls: number of times :meth:`features` ran the network (for cache checks).
        feature_seconds: total wall time spent in :meth:`features`.
        volume_seconds: total wall time spent in :meth:`volume`.
    """

    name = "mccnn"

    def __init__(
        self,
        *,
        architecture: Literal["fast", "accurate"] = "fast",
        device: str = "auto",
        backend: Literal["auto", "torch", "onnx"] = "torch",
        num_threads: int | None = None,
        channel_order: Literal["bgr", "rgb"] = "bgr",
        max_chunk_elements: int = 1 << 24,
        disparity_bias: float | None = None,
    ) -> None:
        if architecture not in ARCHITECTURES:
            raise InputError(f"architecture must be one of {ARCHITECTURES}, got {architecture!r}")
        if backend not in ("auto", "torch", "onnx"):
            raise InputError(f"backend must be 'auto', 'torch' or 'onnx', got {backend!r}")
        if backend == "onnx" and architecture != "fast":
            raise InputError("backend='onnx' is available for architecture='fast' only", "mccnn")
        if channel_order not in ("bgr", "rgb"):
            raise InputError(f"channel_order must be 'bgr' or 'rgb', got {channel_order!r}")
        if max_chunk_elements < 1 << 16:
            raise InputError("max_chunk_elements must be at least 65536", "mccnn")
        torch = _torch()
        self.architecture = architecture
        self.channel_order = channel_order
        self.device = resolve_device(device)
        if backend == "auto":
            backend = "torch"
            if architecture == "fast" and self.device == "cpu":
                if importlib.util.find_spec("onnxruntime") is not None:
                    backend = "onnx"
        self.backend = backend
        self.max_chunk_elements = int(max_chunk_elements)
        if disparity_bias is None:
            disparity_bias = ACCURATE_BIAS_PX if architecture == "accurate" else 0.0
        if not -1.0 < float(disparity_bias) < 1.0:
            raise InputError(f"disparity_bias must be in (-1, 1) px, got {disparity_bias}")
        self.disparity_bias = float(disparity_bias)
        if num_threads is not None:
            torch.set_num_threads(int(num_threads))
        #: fast: 1 - cos in [0, 2] (2 = opposite); accurate: 1 - sigmoid in [0, 1]
        self.invalid_cost = 2.0 if architecture == "fast" else 1.0
        self.net = load_network(architecture, self.device)
        self._onnx_session: Any = None
        if backend == "onnx":
            self._onnx_session = _onnx_session(self.device)
        self.feature_calls = 0
        self.feature_seconds = 0.0
        self.volume_seconds = 0.0

    def __repr__(self) -> str:
        return (
            f"MCCNNCost(architecture={self.architecture!r}, device={self.device!r}, "
            f"backend={self.backend!r})"
        )

    # ---------------------------------------------------------------------------------------
    def guide_image(self, image: np.ndarray) -> np.ndarray:
        """The normalised grey image (``(H, W)`` float32) the network sees, for SGM's
        intensity-gradient penalty rule (Zbontar's ``tau_so`` is in these units)."""
        return normalized_gray(image, channel_order=self.channel_order)

    def features(self, image: np.ndarray) -> MCCNNFeatures:
        """Per-pixel features of one image.

        Args:
            image: ``(H, W)`` or ``(H, W, 3)`` uint8 image (colour in ``channel_order``).

        Returns:
            :class:`MCCNNFeatures` with ``data`` of shape ``(H, W, C)`` on ``self.device``.
        """
        img = np.asarray(image)
        if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
            raise InputError(f"image must be (H, W) or (H, W, 3), got shape {img.shape}", "mccnn")
        if img.shape[0] < 2 or img.shape[1] < 2:
            raise InputError(f"image too small for MC-CNN: {img.shape}", "mccnn")
        torch = _torch()
        t0 = time.perf_counter()
        gray = normalized_gray(img, channel_order=self.channel_order)
        padded = np.pad(gray, PAD, mode="reflect" if min(gray.shape) > PAD else "symmetric")
        padded = np.ascontiguousarray(padded, dtype=np.float32)
        if self._onnx_session is not None:
            out = self._onnx_session.run(None, {"input": padded})[0]  # (64, H, W)
            feats = torch.from_numpy(np.ascontiguousarray(out)).to(self.device)
            feats = torch.nn.functional.normalize(feats, p=2, dim=0)
        else:
            x = torch.from_numpy(padded).to(self.device)[None, None]
            with torch.inference_mode():
                feats = self.net.conv_blocks(x)[0]  # (C, H, W)
                if self.architecture == "fast":
                    feats = torch.nn.functional.normalize(feats, p=2, dim=0)
        with torch.inference_mode():
            data = feats.permute(1, 2, 0).contiguous()  # (H, W, C)
        if self.device.startswith("cuda"):
            torch.cuda.synchronize()
        dt = time.perf_counter() - t0
        self.feature_calls += 1
        self.feature_seconds += dt
        return MCCNNFeatures(data=data, gray=gray, architecture=self.architecture, seconds=dt)

    def volume(
        self,
        left_features: MCCNNFeatures,
        right_features: MCCNNFeatures,
        min_disparity: int,
        num_disparities: int,
    ) -> np.ndarray:
        """Cost volume ``cost[y, x, k]`` of left ``(x, y)`` against right ``(x - d_k, y)``.

        Args:
            left_features: features of the left image.
            right_features: features of the right image (same size).
            min_disparity: ``d_0`` in pixels (may be negative).
            num_disparities: ``D >= 1``; ``d_k = min_disparity + k``.

        Returns:
            ``(H, W, D)`` float32, lower is better; ``invalid_cost`` where ``x - d_k`` is
            outside the image. No NaN.
        """
        for f, what in ((left_features, "left"), (right_features, "right")):
            if not isinstance(f, MCCNNFeatures):
                raise InputError(f"{what} features are not MC-CNN features ({type(f).__name__})")
            if f.architecture != self.architecture:
                raise InputError(
                    f"{what} features come from the {f.architecture!r} network, "
                    f"this cost is {self.architecture!r}"
                )
        if left_features.shape != right_features.shape:
            raise InputError(
                f"left and right features differ in size: {left_features.shape} vs "
                f"{right_features.shape}"
            )
        if int(num_disparities) < 1:
            raise InputError(f"num_disparities must be >= 1, got {num_disparities}", "mccnn")
        torch = _torch()
        t0 = time.perf_counter()
        fl = left_features.data.to(self.device)
        fr = right_features.data.to(self.device)
        dmin, nd = int(min_disparity), int(num_disparities)
        b = self.disparity_bias
        lo = math.floor(b)  # cost'(d_k) = (1 - f) cost(d_k + lo) + f cost(d_k + lo + 1)
        frac = b - lo
        extra = 1 if frac > 0 else 0
        build = self._fast_volume if self.architecture == "fast" else self._accurate_volume
        with torch.inference_mode():
            vol = build(fl, fr, dmin + lo, nd + extra)
            if extra:
                valid = self._valid_mask(vol.shape[1], dmin + lo, nd + extra)[None]
                a, c = vol[..., :nd], vol[..., 1:]
                va, vc = valid[..., :nd], valid[..., 1:]
                mixed = (1.0 - frac) * a + frac * c
                # d_k itself is a (bias > 0) or c (bias < 0); next to the image border, where
                # its neighbour is outside, it keeps its own cost; where it is outside itself,
                # invalid_cost as the protocol says
                own, v_own = (a, va) if lo == 0 else (c, vc)
                vol = torch.where(va & vc, mixed, own)
                vol = vol.masked_fill(~v_own, self.invalid_cost)
            out = vol.contiguous().cpu().numpy()
        self.volume_seconds += time.perf_counter() - t0
        return out

    # ---------------------------------------------------------------------------------------
    def _valid_mask(self, width: int, dmin: int, ndisp: int) -> torch.Tensor:
        torch = _torch()
        x = torch.arange(width, device=self.device)[:, None]
        xr = x - (dmin + torch.arange(ndisp, device=self.device)[None, :])
        return (xr >= 0) & (xr < width)  # (W, D)

    def _fast_volume(
        self, fl: torch.Tensor, fr: torch.Tensor, dmin: int, ndisp: int
    ) -> torch.Tensor:
        """``1 - <fl[y, x], fr[y, x - d]>`` by tiled batched matmul.

        Left columns are cut in tiles of ``T``; a tile ``[x0, x0 + T)`` meets the right
        columns ``[x0 - dmax, x0 + T - dmin)``, so one ``(T, C) x (C, T + D - 1)`` product per
        (row, tile) holds every needed dot product, read back along a diagonal band.
        """
        torch = _torch()
        H, W, C = fl.shape
        D = ndisp
        dmax = dmin + D - 1
        T = int(min(max(32, D), max(W, 1)))
        ntiles = -(-W // T)
        band = T + D - 1
        # right features padded so that padded column j is right column j - dmax
        L = ntiles * T + D - 1
        rp = torch.zeros((H, L, C), dtype=fl.dtype, device=fl.device)
        lo, hi = max(0, dmax), min(L, dmax + W)
        if hi > lo:
            rp[:, lo:hi] = fr[:, lo - dmax : hi - dmax]
        lp = fl
        if ntiles * T != W:
            lp = torch.zeros((H, ntiles * T, C), dtype=fl.dtype, device=fl.device)
            lp[:, :W] = fl
        out = torch.empty((H, ntiles * T, D), dtype=torch.float32, device=fl.device)
        rows = max(1, self.max_chunk_elements // max(1, ntiles * T * band))
        for y0 in range(0, H, rows):
            y1 = min(H, y0 + rows)
            n = y1 - y0
            a = lp[y0:y1].reshape(n * ntiles, T, C)
            b = rp[y0:y1].unfold(1, band, T)  # (n, ntiles, C, band)
            b = b.reshape(n * ntiles, C, band)
            s = torch.bmm(a, b)  # (n*ntiles, T, band): s[., t, j] = <l[x0+t], r[x0-dmax+j]>
            diag = s.as_strided((n * ntiles, T, D), (T * band, band + 1, 1))  # j = t + kk
            # kk = D - 1 - k
            out[y0:y1] = (1.0 - diag.flip(-1)).reshape(n, ntiles * T, D)
        out = out[:, :W]
        out.masked_fill_(~self._valid_mask(W, dmin, D)[None], self.invalid_cost)
        return out

    def _accurate_volume(
        self, fl: torch.Tensor, fr: torch.Tensor, dmin: int, ndisp: int
    ) -> torch.Tensor:
        """``1 - head(concat(fl[y, x], fr[y, x - d]))`` in chunks of rows, one disparity at a
        time; the head's first layer is applied to each side once."""
        torch = _torch()
        H, W, C = fl.shape
        D = ndisp
        head = self.net.fl_blocks
        lin0 = head[0]
        w_l, w_r = lin0.weight[:, :C], lin0.weight[:, C:]
        rest = head[1:]
        hidden = w_l.shape[0]
        out = torch.full((H, W, D), self.invalid_cost, dtype=torch.float32, device=fl.device)
        rows = max(1, self.max_chunk_elements // max(1, W * hidden * 2))
        for y0 in range(0, H, rows):
            y1 = min(H, y0 + rows)
            pl = fl[y0:y1] @ w_l.T + lin0.bias  # (n, W, hidden)
            pr = fr[y0:y1] @ w_r.T
            for k in range(D):
                d = dmin + k
                xl0, xl1 = max(0, d), min(W, W + d)
                if xl1 <= xl0:
                    continue
                h = pl[:, xl0:xl1] + pr[:, xl0 - d : xl1 - d]
                sim = rest(h)[..., 0]  # rest starts with the ReLU after layer 0
                out[y0:y1, xl0:xl1, k] = 1.0 - sim
        return out


def _onnx_session(device: str) -> Any:
    ort = _require("onnxruntime", "onnxruntime")
    providers = ["CPUExecutionProvider"]
    if device.startswith("cuda") and "CUDAExecutionProvider" in ort.get_available_providers():
        providers.insert(0, "CUDAExecutionProvider")
    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    with weight_path("onnx_fast").open("rb") as fh:
        model_bytes = fh.read()
    return ort.InferenceSession(model_bytes, sess_options=opts, providers=providers)


# --------------------------------------------------------------------------------------------
# matcher presets
# --------------------------------------------------------------------------------------------
def _default_device() -> str:
    return os.environ.get("MOTIONSTEREO_MCCNN_DEVICE", "auto")


def preset_fast(*, device: str | None = None, backend: str = "auto", **overrides: Any) -> Any:
    """``mccnn-fast``: MC-CNN fast cost, 4-path SGM with Zbontar & LeCun's two-image penalty
    rule, refinement.

    Penalties are in cost units (``1 - cos`` in ``[0, 2]``, the scale of Zbontar's ``-cos``),
    tuned with the full matcher on the 19 shared Middlebury scenes (``benchmarks/middlebury.py``;
    see ``_FAST_PRESET``). Zbontar's Middlebury-fast values (P1 2.3, P2 24.3, Q1 4, Q2 8,
    V 1.5, D 0.08) are the starting point; a larger step threshold and Q2 and somewhat lower
    penalties do better here.

    Args:
        device: ``"auto"``, ``"cpu"`` or ``"cuda"`` for the network; None reads the
            environment variable ``MOTIONSTEREO_MCCNN_DEVICE`` (default ``"auto"``).
        backend: ``"auto"`` (ONNX Runtime int8 network on the CPU when ``onnxruntime`` is
            installed, PyTorch otherwise and on CUDA), ``"torch"`` or ``"onnx"``.
        **overrides: any other :class:`~motionstereo.stereo.matcher.MatcherConfig` field.

    Returns:
        The :class:`~motionstereo.stereo.matcher.MatcherConfig`.
    """
    from motionstereo.stereo.matcher import MatcherConfig

    params = dict(_FAST_PRESET)
    params.update(overrides)
    return MatcherConfig(
        cost="mccnn",
        cost_params={
            "architecture": "fast", "device": device or _default_device(), "backend": backend
        },
        **params,
    )


def preset_accurate(*, device: str | None = None, **overrides: Any) -> Any:
    """``mccnn-accurate``: MC-CNN accurate cost (learned similarity head) with SGM.

    Two orders of magnitude slower than ``mccnn-fast`` on a CPU (about 75 s for the cost
    volume of the 384x288 Tsukuba pair with 16 disparities on 2 shared cores); meant for a CUDA
    device. The shipped weights place cost minima half a pixel too far; the cost corrects it
    (``disparity_bias``, :data:`ACCURATE_BIAS_PX`).

    Args:
        device: ``"auto"``, ``"cpu"`` or ``"cuda"``; None reads ``MOTIONSTEREO_MCCNN_DEVICE``.
        **overrides: any other :class:`~motionstereo.stereo.matcher.MatcherConfig` field.

    Returns:
        The :class:`~motionstereo.stereo.matcher.MatcherConfig`.
    """
    from motionstereo.stereo.matcher import MatcherConfig

    params = dict(_ACCURATE_PRESET)
    params.update(overrides)
    return MatcherConfig(
        cost="mccnn",
        cost_params={
            "architecture": "accurate", "device": device or _default_device(), "backend": "torch"
        },
        **params,
    )


#: tuned with the full matcher on the 19 shared Middlebury scenes (quarter-size 2014 and the
#: 2001-2006 sets, ONNX features, cost volumes cached, weighted dense bad-2.0):
#: * lr_tolerance 0.6 instead of 1.0 (the left disparity is sub-pixel, the right one an
#:   integer; 1.0 accepts winners one disparity off): 0.1073 -> 0.1038, 18 of 19 scenes better
#:   (0.5-0.75 within 0.0003); equiangular fit, bilateral filter and border_cost 0.3: 0.1021;
#: * Zbontar's SGM rule (sgm_rule "zbontar", 4 paths) with his Middlebury-fast values: 0.1031;
#:   coordinate descent on P1, P2, tau, Q1, Q2, V gave a flat optimum at P1 1.4, P2 14,
#:   tau 0.2, Q1 5, Q2 16, V 1.5: 0.0982 (16 of 19 scenes better than without the rule);
#: * half-split check (descent from Zbontar's values on one half, scored on the other): tuned
#:   on the 8 MiddEval3 scenes, MiddEval2 scores 0.0750 (0.0773 without the rule, 0.0748 with
#:   these values); tuned on the 11 MiddEval2 scenes (P1 3, P2 18.7, Q2 18), MiddEval3 scores
#:   0.1393 (0.1386 without the rule, 0.1325 with these values): P1 is the sensitive value;
#: * no gain (within 0.0005) or worse: 8 paths (+0.0008), cross aggregation before SGM
#:   (+0.006) or after it (+0.002), Zbontar's thresholded blur (+0.0007), median 3 or 7,
#:   parabola fit, uniqueness 0.02, border_cost 0.25 / 0.4, lr_tolerance 0.5 / 0.75.
_FAST_PRESET: dict[str, Any] = {
    "sgm_paths": 4,
    "sgm_rule": "zbontar",
    "P1": 1.4,
    "P2": 14.0,
    "sgm_tau": 0.2,
    "sgm_q1": 5.0,
    "sgm_q2": 16.0,
    "sgm_v": 1.5,
    "uniqueness": 0.0,
    "lr_check": True,
    "lr_tolerance": 0.6,
    "subpixel": "equiangular",
    "fill": True,
    "median": 5,
    "bilateral": True,
    "border_cost": 0.3,
}
#: the accurate cost (1 - sigmoid, in [0, 1]) was tuned on Tsukuba and crops of Venus and
#: Teddy only (a CPU needs minutes per scene), where P1 0.5 / P2 5 beat 0.1-0.3 / 1-3; verify
#: on the whole benchmark on a GPU (benchmarks/gpu_check.sh)
_ACCURATE_PRESET: dict[str, Any] = {
    "sgm_paths": 8,
    "P1": 0.5,
    "P2": 5.0,
    "p2_gamma": 3.0,
    "uniqueness": 0.0,
    "lr_check": True,
    "lr_tolerance": 1.0,
    "subpixel": "parabola",
    "fill": True,
    "median": 5,
    "border_cost": 0.2,
}
