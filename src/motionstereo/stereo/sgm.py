"""Semi-global matching (Hirschmüller 2008): cost aggregation along 4 or 8 scan-line paths.

``L_r(p, d) = C(p, d) + min(L_r(p-r, d), L_r(p-r, d+-1) + P1, min_k L_r(p-r, k) + P2)
- min_k L_r(p-r, k)``, summed over the paths. P2 adapts to the intensity step along the path:
``P2(p) = max(P1, P2 * min(1, gamma / |I(p) - I(p-r)|))`` (the ``P2' / |dI|`` rule; ``gamma``
in intensity levels, 0 switches the adaptation off).

Two implementations give the same results: float32 kernels for any volume, and exact integer
kernels (:func:`._kernels._isweep`: int16 path costs, uint16 sums, winners from int32 keys
``cost << shift | d``) that :func:`sgm` and :func:`sgm_wta` pick for uint8/uint16 costs with
integer penalties and ``gamma`` 0 (census presets), several times faster. The kernels live in
:mod:`._kernels` with the winner-takes-all ones they call (one file per numba call chain).
"""

from __future__ import annotations

import numpy as np

from motionstereo.errors import InputError
from motionstereo.stereo._checks import check_image, check_range, check_volume, to_gray
from motionstereo.stereo._kernels import (
    _IMAX_PATH,
    _add,
    _isweep,
    _isweep4_first,
    _isweep4_last,
    _sgm_parallel,
    _sweep,
    _wta_buffers,
)
from motionstereo.stereo._kernels import key_shift as key_shift
from motionstereo.stereo.disparity import WTAResult
from motionstereo.stereo.refine import _mode_code


def _integer_penalties(volume: np.ndarray, paths: int, P1: float, P2: float, gamma: float):
    """``(p1, p2)`` as ints when the exact integer kernels apply to this volume, else None.

    They apply to uint8/uint16 costs with integer penalties and a constant P2 (``gamma`` 0),
    when one path's cost (at most ``max cost + P2``) fits int16 and the sum of the paths
    fits uint16; their results then equal the float32 kernels' (integers are exact there).
    """
    if gamma != 0 or volume.dtype not in (np.uint8, np.uint16):
        return None
    if not (float(P1).is_integer() and float(P2).is_integer()):
        return None
    cmax = 255 if volume.dtype == np.uint8 else int(volume.max())
    if cmax + P2 > _IMAX_PATH or paths * (cmax + P2) > 65535:
        return None
    return int(P1), int(P2)


def sgm(
    volume: np.ndarray,
    image: np.ndarray,
    *,
    paths: int = 8,
    P1: float = 10.0,
    P2: float = 120.0,
    gamma: float = 0.0,
    threads: int = 1,
) -> np.ndarray:
    """Semi-global aggregation of a cost volume.

    Args:
        volume: ``(H, W, D)`` cost volume, lower is better (uint8/uint16/float32, ...).
        image: ``(H, W)`` or ``(H, W, 3)`` uint8 left image, for the P2 adaptation.
        paths: 4 (horizontal and vertical) or 8 (plus the diagonals).
        P1: penalty for a disparity change of 1 between neighbours, cost units.
        P2: penalty for larger changes, cost units (>= P1).
        gamma: intensity step (levels) above which P2 shrinks as ``P2 * gamma / |dI|``
            (never below P1); 0 keeps P2 constant.
        threads: 2 runs the forward and backward sweeps in two threads (numba), 1 serially;
            float32 kernels only (the integer ones run serially: on this 2-vCPU machine
            two threads were slower, 55 vs 36 ms wall for a 640x360x32 volume).

    Returns:
        ``(H, W, D)`` float32 summed path costs (scale: ``paths`` x cost units).
    """
    volume = check_volume(volume)
    image = check_image(image, "SGM guide image")
    _check_sgm_args(volume, image, paths, P1, P2, gamma)
    gray = to_gray(image)
    vol = np.ascontiguousarray(volume)
    ipen = _integer_penalties(vol, paths, P1, P2, gamma)
    if ipen is not None:  # exact integer kernels; the winners they take are not used
        S16 = np.empty(vol.shape, dtype=np.uint16)
        out = _wta_buffers(*vol.shape)
        if paths == 4:
            _isweep4_first(vol, *ipen, S16)
            _isweep4_last(vol, *ipen, S16, True, 0, 0.0, 0, False, out)
        else:
            _isweep(vol, *ipen, 1, True, S16, False, False, 0, 0.0, 0, False, out)
            _isweep(vol, *ipen, -1, True, S16, True, True, 0, 0.0, 0, False, out)
        return S16.astype(np.float32)
    args = (np.float32(P1), np.float32(P2), np.float32(gamma))
    if threads > 1:
        S2 = np.empty((2, *vol.shape), dtype=np.float32)
        _sgm_parallel(vol, gray, *args, paths == 8, S2, _dummy_wta_args())
        S = S2[0]
        _add(S, S2[1])
        return S
    S = np.empty(vol.shape, dtype=np.float32)
    dummy = _dummy_wta_args()
    _sweep(vol, gray, *args, 1, paths == 8, S, False, False, dummy)
    _sweep(vol, gray, *args, -1, paths == 8, S, True, False, dummy)
    return S


def sgm_wta(
    volume: np.ndarray,
    image: np.ndarray,
    min_disparity: int,
    *,
    paths: int = 8,
    P1: float = 10.0,
    P2: float = 120.0,
    gamma: float = 0.0,
    uniqueness: float = 0.0,
    subpixel: str = "equiangular",
    with_right: bool = True,
    keep_volume: bool = True,
    workspace: np.ndarray | None = None,
) -> tuple[np.ndarray | None, WTAResult]:
    """:func:`sgm` followed by :func:`.disparity.winner_takes_all`, fused.

    The winner of each pixel is taken in the last sweep right after its summed costs are
    complete, which saves a pass over the volume; results equal the two stages run apart.
    Integer volumes (uint8/uint16) with integer penalties and ``gamma`` 0 run on exact int16
    kernels (path costs int16, sums uint16) that are several times faster than the float32
    ones; the right-image winners then come from the same summed costs, along their
    diagonals, without a second pass.

    Args:
        volume, image, paths, P1, P2, gamma: as for :func:`sgm`.
        min_disparity: disparity of index 0, pixels.
        uniqueness, subpixel, with_right: as for :func:`.disparity.winner_takes_all`.
        keep_volume: return the summed costs (False saves writing them back: integer kernels
            only; the float32 ones always return them).
        workspace: ``(H, W, D)`` uint16 buffer the integer kernels may use for the sums of
            the first sweep (reused from call to call by :class:`.matcher.DenseMatcher`);
            ignored when of another shape or dtype.

    Returns:
        ``(S, wta)``: the ``(H, W, D)`` summed costs (float32, or uint16 from the integer
        kernels, which is then ``workspace`` when given; None when not ``keep_volume`` there)
        and the :class:`WTAResult`.
    """
    volume = check_volume(volume)
    image = check_image(image, "SGM guide image")
    _check_sgm_args(volume, image, paths, P1, P2, gamma)
    min_d, _ = check_range(min_disparity, volume.shape[2])
    if uniqueness < 0:
        raise InputError(f"uniqueness ratio must be >= 0, got {uniqueness}")
    mode = _mode_code(subpixel)
    gray = to_gray(image)
    vol = np.ascontiguousarray(volume)
    H, W, D = vol.shape
    disp, idx, margin, unique, right, rc, ri = _wta_buffers(H, W, D)
    wta_args = (
        min_d,
        float(uniqueness),
        mode,
        bool(with_right),
        disp,
        idx,
        margin,
        unique,
        right,
        rc,
        ri,
    )
    ipen = _integer_penalties(vol, paths, P1, P2, gamma)
    if ipen is not None:
        S16 = workspace
        if S16 is None or S16.shape != vol.shape or S16.dtype != np.uint16:
            S16 = np.empty(vol.shape, dtype=np.uint16)
        out = (disp, idx, margin, unique, right, rc, ri)
        wargs = (min_d, float(uniqueness), mode, bool(with_right), out)
        if paths == 4:
            _isweep4_first(vol, *ipen, S16)
            _isweep4_last(vol, *ipen, S16, keep_volume, *wargs)
        else:
            _isweep(vol, *ipen, 1, True, S16, False, False, *wargs)
            _isweep(vol, *ipen, -1, True, S16, True, keep_volume, *wargs)
        return (S16 if keep_volume else None), WTAResult(
            disp, idx, margin, unique, right if with_right else None
        )
    args = (np.float32(P1), np.float32(P2), np.float32(gamma))
    S = np.empty(vol.shape, dtype=np.float32)
    _sweep(vol, gray, *args, 1, paths == 8, S, False, False, wta_args)
    _sweep(vol, gray, *args, -1, paths == 8, S, True, True, wta_args)
    return S, WTAResult(disp, idx, margin, unique, right if with_right else None)


def _dummy_wta_args() -> tuple:
    disp, idx, margin, unique, right, rc, ri = _wta_buffers(1, 1, 1)
    return (0, 0.0, 0, False, disp, idx, margin, unique, right, rc, ri)


def _check_sgm_args(volume, image, paths, P1, P2, gamma) -> None:
    if image.shape[:2] != volume.shape[:2]:
        raise InputError(
            f"SGM guide image {image.shape[:2]} and cost volume {volume.shape[:2]} differ in size"
        )
    if paths not in (4, 8):
        raise InputError(f"SGM paths must be 4 or 8, got {paths}")
    if not (0 <= P1 <= P2):
        raise InputError(f"SGM penalties need 0 <= P1 <= P2, got P1={P1}, P2={P2}")
    if gamma < 0:
        raise InputError(f"SGM gamma must be >= 0, got {gamma}")
