"""MC-CNN matching cost: weights from the installed wheel, exact volumes, feature cache,
accuracy against OpenCV SGBM on a shared Middlebury scene, CPU/GPU agreement."""

from __future__ import annotations

import importlib.util
import math
import socket
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the mccnn extra (torch) is not installed")
if importlib.util.find_spec("mc_cnn") is None:  # pragma: no cover
    pytest.skip("the mccnn package is not installed", allow_module_level=True)

from motionstereo.errors import InputError  # noqa: E402
from motionstereo.stereo import DenseMatcher, get_preset  # noqa: E402
from motionstereo.stereo.cost import make_cost  # noqa: E402
from motionstereo.stereo.cost import mccnn as M  # noqa: E402, N812

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data" / "middlebury"
SCENE = DATA / "MiddEval3" / "trainingQ" / "ArtL"


def _texture(h: int, w: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.integers(0, 256, (h, w), np.uint8), (0, 0), 1.0)


@pytest.fixture
def no_network(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any attempt to open a network connection fails the test."""

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("network access attempted")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket.socket, "connect_ex", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)


# ------------------------------------------------------------------------ weights, errors
@pytest.mark.parametrize("architecture", ["fast", "accurate"])
def test_weights_load_from_installed_package(
    no_network: None, monkeypatch: pytest.MonkeyPatch, architecture: str
) -> None:
    import mc_cnn

    monkeypatch.setattr(M, "_MODEL_CACHE", {})  # force a real load
    path = M.weight_path(architecture)
    assert Path(str(path)).is_file()
    assert Path(str(path)).resolve().is_relative_to(Path(mc_cnn.__file__).resolve().parent)
    net = M.load_network(architecture, "cpu")
    ref = torch.load(str(path), map_location="cpu", weights_only=True)["model"]
    got = net.state_dict()
    assert set(got) == set(ref)
    for k, v in ref.items():
        assert torch.equal(got[k], v), k
    # the packages whose imports we avoid (their engines need json_checker / rasterio)
    assert "mc_cnn.inference_engine" not in sys.modules


def test_missing_torch_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "torch", None)  # import torch -> ImportError
    with pytest.raises(InputError, match="'torch' package"):
        make_cost("mccnn", architecture="fast", device="cpu")


def test_missing_mccnn_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(M, "_MODEL_CACHE", {})
    for name in [n for n in sys.modules if n == "mc_cnn" or n.startswith("mc_cnn.")]:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.setitem(sys.modules, "mc_cnn", None)
    with pytest.raises(InputError, match="'mccnn' package"):
        M.MCCNNCost(architecture="fast", device="cpu")
    # the preset itself resolves (no heavy import), the matcher reports the package
    with pytest.raises(InputError, match="mccnn"):
        DenseMatcher("mccnn-fast")


def test_bad_arguments() -> None:
    with pytest.raises(InputError, match="architecture"):
        M.MCCNNCost(architecture="huge", device="cpu")
    with pytest.raises(InputError, match="backend"):
        M.MCCNNCost(architecture="fast", device="cpu", backend="tf")
    with pytest.raises(InputError, match="onnx"):
        M.MCCNNCost(architecture="accurate", device="cpu", backend="onnx")
    if not torch.cuda.is_available():
        with pytest.raises(InputError, match="CUDA"):
            M.MCCNNCost(architecture="fast", device="cuda")
    cost = M.MCCNNCost(architecture="fast", device="cpu")
    a = cost.features(_texture(20, 30))
    b = cost.features(_texture(20, 31))
    with pytest.raises(InputError, match="differ in size"):
        cost.volume(a, b, 0, 4)
    with pytest.raises(InputError, match="num_disparities"):
        cost.volume(a, a, 0, 0)
    with pytest.raises(InputError, match="shape"):
        cost.features(np.zeros((4, 4, 2), np.uint8))


# ------------------------------------------------------------------------ features, volumes
def test_features_normalised_padded_and_cost_protocol() -> None:
    from motionstereo.stereo.cost import MatchingCost

    cost = make_cost("mccnn", architecture="fast", device="cpu", backend="torch")
    assert isinstance(cost, MatchingCost) and cost.name == "mccnn"
    img = cv2.cvtColor(_texture(40, 56), cv2.COLOR_GRAY2BGR)
    f = cost.features(img)
    assert f.data.shape == (40, 56, 64) and f.shape == (40, 56)
    norms = torch.linalg.vector_norm(f.data, dim=-1)
    assert torch.allclose(norms, torch.ones_like(norms), atol=1e-4)  # border pixels too
    g = f.gray
    assert abs(float(g.mean())) < 1e-4 and abs(float(g.std()) - 1.0) < 1e-3
    # grey conversion and normalisation: a brightness/contrast change gives the same features
    f2 = cost.features(np.clip(img.astype(np.float32) * 0.5 + 40, 0, 255).astype(np.uint8))
    assert float((f.data * f2.data).sum(-1).mean()) > 0.98


def _reference_fast(fl: np.ndarray, fr: np.ndarray, dmin: int, nd: int, inv: float) -> np.ndarray:
    H, W, _ = fl.shape
    out = np.full((H, W, nd), inv, np.float32)
    for k in range(nd):
        d = dmin + k
        for x in range(W):
            if 0 <= x - d < W:
                out[:, x, k] = 1.0 - (fl[:, x] * fr[:, x - d]).sum(-1)
    return out


@pytest.mark.parametrize(("dmin", "nd"), [(0, 24), (-5, 13), (3, 1), (0, 70)])
def test_fast_volume_is_exact_and_finite(dmin: int, nd: int) -> None:
    cost = M.MCCNNCost(
        architecture="fast", device="cpu", backend="torch", max_chunk_elements=1 << 16
    )
    left, right = _texture(23, 61, 1), _texture(23, 61, 2)
    fl, fr = cost.features(left), cost.features(right)
    vol = cost.volume(fl, fr, dmin, nd)
    assert vol.shape == (23, 61, nd) and vol.dtype == np.float32
    assert np.isfinite(vol).all()
    ref = _reference_fast(fl.data.numpy(), fr.data.numpy(), dmin, nd, cost.invalid_cost)
    np.testing.assert_allclose(vol, ref, atol=2e-5)
    # the last columns are real costs (mccnn 1.4.1's C++ kernel leaves NaN there)
    if dmin >= 0 and nd < 61:
        assert (vol[:, -7:, :] < cost.invalid_cost).all()


@pytest.mark.slow
def test_accurate_volume_matches_the_networks_head() -> None:
    cost = M.MCCNNCost(architecture="accurate", device="cpu", max_chunk_elements=1 << 16,
                       disparity_bias=0.0)
    left, right = _texture(12, 40, 3), _texture(12, 40, 4)
    fl, fr = cost.features(left), cost.features(right)
    assert fl.data.shape == (12, 40, 112) and bool((fl.data >= 0).all())  # ReLU output
    dmin, nd = -2, 9
    vol = cost.volume(fl, fr, dmin, nd)
    assert np.isfinite(vol).all() and vol.min() >= 0.0 and vol.max() <= 1.0
    a, b = fl.data, fr.data
    W = a.shape[1]
    with torch.inference_mode():
        for k in range(nd):
            d = dmin + k
            for x in (0, 1, 17, W - 1):
                if 0 <= x - d < W:
                    s = cost.net.fl_blocks(torch.cat([a[:, x], b[:, x - d]], dim=-1))[:, 0]
                    np.testing.assert_allclose(vol[:, x, k], 1.0 - s.numpy(), atol=1e-5)
                else:
                    assert (vol[:, x, k] == cost.invalid_cost).all()


@pytest.mark.parametrize("bias", [0.5, -0.25])
def test_disparity_bias_resamples_the_volume(bias: float) -> None:
    plain = M.MCCNNCost(architecture="fast", device="cpu", backend="torch")
    shifted = M.MCCNNCost(architecture="fast", device="cpu", backend="torch",
                          disparity_bias=bias)
    fl, fr = plain.features(_texture(16, 40, 9)), plain.features(_texture(16, 40, 10))
    dmin, nd = 2, 10
    lo = math.floor(bias)
    ref = plain.volume(fl, fr, dmin + lo, nd + 1)  # disparities dmin + lo ... dmin + lo + nd
    got = shifted.volume(fl, fr, dmin, nd)
    frac = bias - lo
    mixed = (1 - frac) * ref[..., :nd] + frac * ref[..., 1:]
    inner = slice(dmin + nd + 1, None)  # columns where both neighbours are inside the image
    np.testing.assert_allclose(got[:, inner], mixed[:, inner], atol=1e-6)
    own = ref[..., :nd] if lo == 0 else ref[..., 1:]
    outside = own == plain.invalid_cost
    assert np.array_equal(got == plain.invalid_cost, outside)
    assert M.MCCNNCost(architecture="accurate", device="cpu").disparity_bias == M.ACCURATE_BIAS_PX
    with pytest.raises(InputError, match="disparity_bias"):
        M.MCCNNCost(architecture="fast", device="cpu", disparity_bias=1.0)


def test_fast_cost_finds_a_known_shift() -> None:
    cost = M.MCCNNCost(architecture="fast", device="cpu", backend="torch")
    tex = _texture(64, 140, 5)
    left, right = tex[:, 20:120], tex[:, 31:131]  # left(x) = right(x - 11)
    vol = cost.volume(cost.features(left), cost.features(right), 0, 20)
    wta = vol.argmin(2)[:, 20:]
    assert np.mean(wta == 11) > 0.97


# ------------------------------------------------------------------------ feature cache
@pytest.mark.slow
@pytest.mark.parametrize("backend", ["torch", "onnx"])
def test_video_frames_compute_features_once_each(backend: str) -> None:
    if backend == "onnx" and importlib.util.find_spec("onnxruntime") is None:
        pytest.skip("onnxruntime not installed")
    n = 5
    tex = _texture(48, 80 + 3 * n, 6)
    frames = [np.ascontiguousarray(tex[:, 3 * i : 3 * i + 80]) for i in range(n)]  # d = 3
    m = DenseMatcher(M.preset_fast(device="cpu", backend=backend))
    assert m.cost.backend == backend
    results = [
        m.match(
            frames[i],
            frames[i + 1],
            min_disparity=0,
            num_disparities=8,
            left_key=i,
            right_key=i + 1,
        )
        for i in range(n - 1)
    ]
    assert m.cost.feature_calls == n  # the network ran once per frame
    assert m.feature_computations == n
    # cached features give the same result as computing them afresh
    fresh = DenseMatcher(M.preset_fast(device="cpu", backend=backend))
    again = fresh.match(frames[2], frames[3], min_disparity=0, num_disparities=8)
    np.testing.assert_array_equal(again.disparity_px, results[2].disparity_px)
    assert fresh.cost.feature_calls == 2
    assert np.nanmedian(results[1].disparity_px[:, 10:]) == pytest.approx(3.0, abs=0.25)


# ------------------------------------------------------------------------ presets, accuracy
def test_presets_resolve() -> None:
    fast, acc = get_preset("mccnn-fast"), get_preset("mccnn-accurate")
    assert fast.cost == acc.cost == "mccnn"
    assert fast.cost_params["architecture"] == "fast"
    assert acc.cost_params["architecture"] == "accurate"
    assert fast.sgm_paths in (4, 8) and 0 < fast.P1 <= fast.P2


def _sgbm_hh(left: np.ndarray, right: np.ndarray, num_d: int) -> np.ndarray:
    m = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=num_d,
        blockSize=5,
        P1=8 * 3 * 25,
        P2=32 * 3 * 25,
        disp12MaxDiff=-1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_HH,
    )
    raw = m.compute(left, right)
    d = raw.astype(np.float32) / 16.0
    d[raw < 0] = np.nan
    return d


@pytest.mark.skipif(not SCENE.is_dir(), reason=f"shared Middlebury data not found at {SCENE}")
def test_mccnn_fast_beats_sgbm_hh_on_middlebury() -> None:
    from motionstereo.evaluate.middlebury import evaluate_disparity, load_scene

    sc = load_scene(SCENE)
    num_d = int(math.ceil(sc.ndisp / 16.0) * 16)
    res = DenseMatcher("mccnn-fast").match(
        sc.left, sc.right, min_disparity=0, num_disparities=num_d
    )
    ours = evaluate_disparity(res.disparity_px, sc.gt_disparity, max_disparity=float(sc.ndisp))
    hh = evaluate_disparity(
        _sgbm_hh(sc.left, sc.right, num_d), sc.gt_disparity, max_disparity=float(sc.ndisp)
    )
    print(
        f"{sc.name}: mccnn-fast dense bad-2.0 {ours.bad_dense[2.0]:.4f}, "
        f"SGBM HH {hh.bad_dense[2.0]:.4f}"
    )
    assert ours.bad_dense[2.0] < hh.bad_dense[2.0]
    assert ours.density == 1.0  # filled everywhere


# ------------------------------------------------------------------------ devices
@pytest.mark.slow
def test_device_check_cpu_path() -> None:
    """The Python entry point that benchmarks/gpu_check.sh runs, on the CPU."""
    from benchmarks import mccnn_check

    info = mccnn_check.run_check(device="cpu", quick=True, data=None)  # synthetic pair
    assert info["device"] == "cpu" and info["scenes"][0]["scene"] == "synthetic"
    row = info["scenes"][0]
    for k in ("mccnn-fast", "mccnn-fast-onnx"):
        assert row[k]["feature_s_per_mpx"] > 0
        assert row[k]["bad2"] < 0.1, row[k]
    agree = info["agreement"]["fast"]
    assert agree["finite"] and agree["max_abs_cost_diff"] < 1e-5
    assert agree["wta_equal_share"] > 0.999
    text = mccnn_check.format_report(info)
    assert "mccnn-fast" in text and "agreement" in text


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("architecture", ["fast", "accurate"])
def test_cpu_and_cuda_agree(architecture: str) -> None:
    left, right = _texture(64, 120, 8), _texture(64, 120, 8)[:, [0] * 6 + list(range(114))]
    vols = []
    for device in ("cpu", "cuda"):
        cost = M.MCCNNCost(architecture=architecture, device=device, backend="torch")
        vols.append(cost.volume(cost.features(left), cost.features(right), 0, 24))
    assert np.abs(vols[0] - vols[1]).max() < 1e-3
    assert np.mean(vols[0].argmin(2) == vols[1].argmin(2)) > 0.995
