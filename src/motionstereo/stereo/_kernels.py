"""The numba kernels of SGM, winner-takes-all and the sub-pixel fit, in one module.

Numba's on-disk cache of a kernel is keyed on its own source file: a kernel calling a kernel
of another file would keep running the callee's old code after that file is edited. The kernels
that call one another (:func:`_sweep`, :func:`_isweep` and :func:`_isweep4_last` take the
winners of each row with :func:`_wta_pixel` / :func:`_wta_row_finish`, which use
:func:`subpixel_offset`'s fit) therefore live here together; :mod:`.sgm`, :mod:`.disparity` and
:mod:`.refine` keep the Python entry points and re-export the names used elsewhere.
``tests/stereo/test_numba_kernels.py`` fails on a new kernel call across files.
"""

from __future__ import annotations

import numba as nb
import numpy as np


# ---------------------------------------------------------------------------- sub-pixel fit
@nb.njit(cache=True, nogil=True)
def subpixel_offset(cm: float, c0: float, cp: float, mode: int) -> float:
    """Offset (-0.5..0.5 px) of the cost minimum from the fit through three costs.

    ``cm, c0, cp`` are the costs at ``d-1, d, d+1`` with ``c0`` the smallest; ``mode`` 1 fits a
    parabola, 2 the equiangular (V-shaped) line pair of Shimizu & Okutomi; 0 returns 0.
    """
    if mode == 1:
        den = cm - 2.0 * c0 + cp
        if den <= 0.0:
            return 0.0
        off = 0.5 * (cm - cp) / den
    elif mode == 2:
        if cm >= cp:
            den = cm - c0
        else:
            den = cp - c0
        if den <= 0.0:
            return 0.0
        off = 0.5 * (cm - cp) / den
    else:
        return 0.0
    return min(max(off, -0.5), 0.5)


@nb.njit(cache=True, nogil=True)
def _subpixel_kernel(vol: np.ndarray, idx: np.ndarray, mode: int) -> np.ndarray:
    H, W, D = vol.shape
    out = np.zeros((H, W), dtype=np.float32)
    for y in range(H):
        for x in range(W):
            k = idx[y, x]
            if k > 0 and k < D - 1:
                out[y, x] = subpixel_offset(
                    float(vol[y, x, k - 1]), float(vol[y, x, k]), float(vol[y, x, k + 1]), mode
                )
    return out



@nb.njit(cache=True, nogil=True)
def _box_subpixel_kernel(
    vol: np.ndarray, idx: np.ndarray, r: int, mode: int, col: np.ndarray, min_slope: float
) -> np.ndarray:
    """Offsets of :func:`subpixel_offset` fitted to the costs at ``idx - 1, idx, idx + 1``
    summed over the ``(2r+1)^2`` box around each pixel (clipped at the image border), 0 where
    ``idx`` is the first or last index, NaN where the box's cost rises by less than
    ``min_slope`` per box pixel from ``idx`` to the higher neighbour (a flat curve; with
    ``min_slope`` 0: where the box's cost is higher at ``idx`` than at both neighbours).

    The box's column sums of every disparity are kept for the rows ``y - r .. y + r`` and
    moved down one row at a time (one row added, one taken off: vectorised over ``x`` and
    the disparities); each pixel then adds ``2r + 1`` column sums at each of its three
    disparities. ``col``: ``(W * D,)`` zeros that hold them, int32 for integer costs (exact),
    float64 for the others."""
    H, W, D = vol.shape
    out = np.zeros((H, W), dtype=np.float32)
    flat = vol.reshape(H, W * D)
    for yy in range(min(r, H - 1) + 1):
        src = flat[yy]
        for i in range(W * D):
            col[i] += src[i]
    for y in range(H):
        for x in range(W):
            k = idx[y, x]
            if k <= 0 or k >= D - 1:
                continue
            sm = col[0] * 0  # the accumulator's type
            s0 = sm
            sp = sm
            x0 = max(x - r, 0)
            x1 = min(x + r + 1, W)
            for xx in range(x0, x1):
                j = xx * D + k
                sm += col[j - 1]
                s0 += col[j]
                sp += col[j + 1]
            n = (x1 - x0) * (min(y + r + 1, H) - max(y - r, 0))
            if float(max(sm, sp) - s0) < min_slope * n:
                out[y, x] = np.nan
            else:
                out[y, x] = subpixel_offset(float(sm), float(s0), float(sp), mode)
        if y + r + 1 < H:
            src = flat[y + r + 1]
            for i in range(W * D):
                col[i] += src[i]
        if y - r >= 0:
            src = flat[y - r]
            for i in range(W * D):
                col[i] -= src[i]
    return out


# ---------------------------------------------------------------------------- winner-takes-all
#: start values of running minima in fastmath kernels (which assume that no value is inf); every
#: cost is below them, so they never survive where a value is used
_F64_MAX = 1.7976931348623157e308
_F32_MAX = np.float32(3.4028235e38)

@nb.njit(cache=True, nogil=True, fastmath=True)
def _wta_pixel(
    v: np.ndarray,
    y: int,
    x: int,
    min_d: int,
    uniq: float,
    mode: int,
    disp: np.ndarray,
    idx: np.ndarray,
    margin: np.ndarray,
    unique: np.ndarray,
) -> None:
    """Winner of one pixel's cost curve ``v`` (D,), written at ``(y, x)`` of the outputs."""
    D = v.shape[0]
    b = v[0]
    for k in range(1, D):  # vectorised min, then the first index holding it
        b = min(b, v[k])
    best = 0
    while v[best] != b:
        best += 1
    sc = _F64_MAX  # finite: fastmath assumes no inf
    for k in range(0, max(best - 1, 0)):
        sc = min(sc, float(v[k]))
    for k in range(min(best + 2, D), D):
        sc = min(sc, float(v[k]))
    bf = float(b)
    if best < 2 and best + 2 >= D:  # no competitor (not ``sc == inf``: fastmath assumes finite)
        margin[y, x] = 1.0
        unique[y, x] = True
    else:
        margin[y, x] = (sc - bf) / sc if sc > 0.0 else 0.0
        unique[y, x] = sc > bf * (1.0 + uniq)
    off = 0.0
    if mode > 0 and best > 0 and best < D - 1:
        off = subpixel_offset(float(v[best - 1]), bf, float(v[best + 1]), mode)
    idx[y, x] = best
    disp[y, x] = np.float32(min_d + best + off)


@nb.njit(cache=True, nogil=True, fastmath=True)
def _right_row(row: np.ndarray, min_d: int, rc: np.ndarray, ri: np.ndarray) -> None:
    """Right-image winners of one row of the volume, ``row`` (W, D): right pixel ``xr`` takes
    ``argmin_k row[xr + min_d + k, k]``; written to ``ri[xr + D]`` (-1 = none)."""
    W, D = row.shape
    for k in range(D):  # disparity-outer: the inner loop has no dependence between pixels
        d = min_d + k
        for xr in range(max(0, -d), min(W, W - d)):
            c = np.float32(row[xr + d, k])
            j = xr + D
            better = c < rc[j]
            ri[j] = k if better else ri[j]
            rc[j] = min(c, rc[j])


@nb.njit(cache=True, nogil=True)
def _right_row_reset(rc: np.ndarray, ri: np.ndarray) -> None:
    rc[:] = _F32_MAX  # finite: _right_row compares with it under fastmath
    ri[:] = -1


@nb.njit(cache=True, nogil=True)
def _right_row_flush(y: int, min_d: int, D: int, ri: np.ndarray, right: np.ndarray) -> None:
    for xr in range(right.shape[1]):
        if ri[xr + D] >= 0:
            right[y, xr] = np.float32(min_d + ri[xr + D])


@nb.njit(cache=True, nogil=True)
def _wta_buffers(H: int, W: int, D: int):
    disp = np.empty((H, W), dtype=np.float32)
    idx = np.empty((H, W), dtype=np.int32)
    margin = np.empty((H, W), dtype=np.float32)
    unique = np.empty((H, W), dtype=np.bool_)
    right = np.full((H, W), np.nan, dtype=np.float32)
    rc = np.empty(W + D, dtype=np.float32)
    ri = np.empty(W + D, dtype=np.int32)
    return disp, idx, margin, unique, right, rc, ri


@nb.njit(cache=True, nogil=True, fastmath=True)
def _wta_kernel(vol: np.ndarray, min_d: int, uniq: float, mode: int, want_right: bool):
    H, W, D = vol.shape
    disp, idx, margin, unique, right, rc, ri = _wta_buffers(H, W, D)
    for y in range(H):
        _right_row_reset(rc, ri)
        for x in range(W):
            _wta_pixel(vol[y, x], y, x, min_d, uniq, mode, disp, idx, margin, unique)
        if want_right:
            _right_row(vol[y], min_d, rc, ri)
            _right_row_flush(y, min_d, D, ri, right)
    return disp, idx, margin, unique, right


# ---------------------------------------------------------------------------- SGM, float32
_BIG = np.float32(1e30)


@nb.njit(cache=True, nogil=True)
def _p2(
    gray: np.ndarray,
    y: int,
    x: int,
    yp: int,
    xp: int,
    p1: np.float32,
    p2: np.float32,
    gamma: np.float32,
) -> np.float32:
    if gamma <= 0:
        return p2
    di = np.float32(abs(np.int32(gray[y, x]) - np.int32(gray[yp, xp])))
    if di <= gamma:
        return p2
    q = p2 * gamma / di
    return q if q > p1 else p1


@nb.njit(cache=True, nogil=True, fastmath=True)
def _row_start(crow: np.ndarray, lc: np.ndarray, lmin: np.ndarray) -> None:
    W, D = crow.shape
    for x in range(W):
        m = _BIG
        for d in range(D):
            v = np.float32(crow[x, d])
            lc[x, d + 1] = v
            m = min(m, v)
        lmin[x] = m


@nb.njit(cache=True, nogil=True, fastmath=True)
def _row_from_prev(
    crow: np.ndarray,
    prev: np.ndarray,
    prev_min: np.ndarray,
    shift: int,
    lc: np.ndarray,
    lmin: np.ndarray,
    gray: np.ndarray,
    y: int,
    yp: int,
    p1: np.float32,
    p2: np.float32,
    gamma: np.float32,
) -> None:
    """One row of a path coming from the previous row; the predecessor of ``x`` is
    ``x - shift`` there (0: vertical, +-1: diagonal); outside the image the path restarts."""
    W, D = crow.shape
    for x in range(W):
        xp = x - shift
        if xp < 0 or xp >= W:
            for d in range(D):
                lc[x, d + 1] = np.float32(crow[x, d])
            continue
        mp = prev_min[xp]
        base = mp + _p2(gray, y, x, yp, xp, p1, p2, gamma)
        for d in range(D):  # vectorises over d
            m = min(min(prev[xp, d + 1], min(prev[xp, d], prev[xp, d + 2]) + p1), base)
            lc[x, d + 1] = np.float32(crow[x, d]) + m - mp
    for x in range(W):
        m = _BIG
        for d in range(D):
            m = min(m, lc[x, d + 1])
        lmin[x] = m


@nb.njit(cache=True, nogil=True, fastmath=True)
def _sweep(
    C: np.ndarray,
    gray: np.ndarray,
    p1: np.float32,
    p2: np.float32,
    gamma: np.float32,
    sign: int,
    diag: bool,
    S: np.ndarray,
    add: bool,
    wta: bool,
    wta_args: tuple,
) -> None:
    """One sweep (``sign`` +1: top-left to bottom-right) of 2 or 4 paths, row by row, written
    into S (added to it when ``add``); with ``wta`` the winners of each completed row are taken
    at once, while its costs are in cache (``wta_args``: see :func:`sgm_wta`)."""
    H, W, D = C.shape
    nd = 3 if diag else 1
    A = np.full((nd, W, D + 2), _BIG, dtype=np.float32)  # previous row, per path
    B = np.full((nd, W, D + 2), _BIG, dtype=np.float32)  # current row
    Am = np.zeros((nd, W), dtype=np.float32)
    Bm = np.zeros((nd, W), dtype=np.float32)
    Lh = np.full((W, D + 2), _BIG, dtype=np.float32)  # horizontal path of the current row
    for iy in range(H):
        y = iy if sign > 0 else H - 1 - iy
        yp = y - sign
        crow = C[y]
        srow = S[y]
        if iy == 0:
            for j in range(nd):
                _row_start(crow, B[j], Bm[j])
        else:
            _row_from_prev(crow, A[0], Am[0], 0, B[0], Bm[0], gray, y, yp, p1, p2, gamma)
            if diag:
                _row_from_prev(crow, A[1], Am[1], sign, B[1], Bm[1], gray, y, yp, p1, p2, gamma)
                _row_from_prev(crow, A[2], Am[2], -sign, B[2], Bm[2], gray, y, yp, p1, p2, gamma)
        # horizontal path, x in sweep order
        x0 = 0 if sign > 0 else W - 1
        hm = _BIG
        for d in range(D):
            v = np.float32(crow[x0, d])
            Lh[x0, d + 1] = v
            hm = min(hm, v)
        for ix in range(1, W):
            x = ix if sign > 0 else W - 1 - ix
            xp = x - sign
            base = hm + _p2(gray, y, x, y, xp, p1, p2, gamma)
            for d in range(D):
                m = min(min(Lh[xp, d + 1], min(Lh[xp, d], Lh[xp, d + 2]) + p1), base)
                Lh[x, d + 1] = np.float32(crow[x, d]) + m - hm
            nm = _BIG
            for d in range(D):
                nm = min(nm, Lh[x, d + 1])
            hm = nm
        for x in range(W):
            s = srow[x]
            if diag:
                if add:
                    for d in range(D):
                        s[d] += Lh[x, d + 1] + B[0, x, d + 1] + B[1, x, d + 1] + B[2, x, d + 1]
                else:
                    for d in range(D):
                        s[d] = Lh[x, d + 1] + B[0, x, d + 1] + B[1, x, d + 1] + B[2, x, d + 1]
            elif add:
                for d in range(D):
                    s[d] += Lh[x, d + 1] + B[0, x, d + 1]
            else:
                for d in range(D):
                    s[d] = Lh[x, d + 1] + B[0, x, d + 1]
        if wta:
            for x in range(W):
                _wta_pixel(
                    srow[x],
                    y,
                    x,
                    wta_args[0],
                    wta_args[1],
                    wta_args[2],
                    wta_args[4],
                    wta_args[5],
                    wta_args[6],
                    wta_args[7],
                )
            if wta_args[3]:
                _right_row_reset(wta_args[9], wta_args[10])
                _right_row(srow, wta_args[0], wta_args[9], wta_args[10])
                _right_row_flush(y, wta_args[0], D, wta_args[10], wta_args[8])
        A, B = B, A
        Am, Bm = Bm, Am


@nb.njit(cache=True, nogil=True, parallel=True)
def _sgm_parallel(C, gray, p1, p2, gamma, diag, S2, dummy):
    for i in nb.prange(2):
        _sweep(C, gray, p1, p2, gamma, 1 - 2 * i, diag, S2[i], False, False, dummy)


@nb.njit(cache=True, nogil=True, fastmath=True)
def _add(a: np.ndarray, b: np.ndarray) -> None:
    fa = a.reshape(-1)
    fb = b.reshape(-1)
    for i in range(fa.shape[0]):
        fa[i] += fb[i]


# ---------------------------------------------------------------------------- integer kernels
#: above every key ``cost << shift | d`` of the integer kernels (int32)
_KBIG = np.int32(2**31 - 1)


@nb.njit(cache=True, nogil=True)
def key_shift(D: int) -> int:
    """Bits of the disparity index in a key ``cost << shift | k`` (k < D)."""
    sh = 1
    while (1 << sh) < D:
        sh += 1
    return sh


@nb.njit(cache=True, nogil=True, inline="always")
def _wta_key_pixel(key: np.ndarray, sh: int, x: int, row: np.ndarray) -> None:
    """Integer winner of one pixel from its keys ``key[k] = cost[k] << sh | k`` (Dp,) int32,
    padded past the D disparities with ``_KBIG`` (neutral; a whole C-contiguous row keeps
    the loops vectorised): one min finds the first minimum, a masked one the best competitor
    at least 2 indices away. Writes ``row[:, x]`` = (winning key, competitor key or _KBIG,
    cost at index - 1, cost at index + 1; the last two are only used for inner indices) for
    :func:`_wta_row_finish` (no branches: they cost more than the two reductions here)."""
    D = key.shape[0]
    m = np.int32((1 << sh) - 1)
    kb = _KBIG
    for k in range(D):
        kb = min(kb, key[k])
    best = kb & m
    ks = _KBIG
    for k in range(D):
        kk = key[k]
        ks = min(ks, kk if abs((kk & m) - best) > 1 else _KBIG)
    row[0, x] = kb
    row[1, x] = ks
    row[2, x] = key[max(best - 1, 0)] >> sh
    row[3, x] = key[min(best + 1, D - 1)] >> sh


@nb.njit(cache=True, nogil=True, fastmath=True)
def _wta_row_finish(
    row: np.ndarray,
    y: int,
    D: int,
    min_d: int,
    uniq: float,
    mode: int,
    disp: np.ndarray,
    idx: np.ndarray,
    margin: np.ndarray,
    unique: np.ndarray,
) -> None:
    """Margin, uniqueness and sub-pixel disparity of one row of integer winners (``row``
    from :func:`_wta_key_pixel`), branch-free over the pixels; the same arithmetic (float64)
    as :func:`_wta_pixel` and :func:`.refine.subpixel_offset`, hence the same results."""
    u1 = 1.0 + uniq
    sh = key_shift(D)
    msk = (1 << sh) - 1
    for x in range(row.shape[1]):  # vectorises over x
        best = row[0, x] & msk
        bf = float(row[0, x] >> sh)
        sc = float(row[1, x] >> sh)
        has = row[1, x] != _KBIG
        m = (sc - bf) / sc if sc > 0.0 else 0.0
        margin[y, x] = np.float32(m if has else 1.0)
        unique[y, x] = (sc > bf * u1) or not has
        cm = float(row[2, x])
        cp = float(row[3, x])
        if mode == 1:
            den = cm - 2.0 * bf + cp
        else:
            den = max(cm, cp) - bf
        off = 0.5 * (cm - cp) / den if den > 0.0 else 0.0
        off = min(max(off, -0.5), 0.5)
        inner = mode > 0 and best > 0 and best < D - 1
        idx[y, x] = best
        disp[y, x] = np.float32(min_d + best + (off if inner else 0.0))


#: chunk of the right-winner update: a constant trip count, which LLVM vectorises fully
_RCHUNK = 32


@nb.njit(cache=True, nogil=True)
def _right_key_row(
    K: np.ndarray, D: int, min_d: int, sh: int, rk: np.ndarray, y: int, right: np.ndarray
) -> None:
    """Right-image winners of one row of keys ``K`` (W, Dp): right pixel ``xr`` takes the
    smallest key ``K[xr + min_d + k, k]`` (ties: smaller k), written to ``right[y]``.

    ``K`` has ``Dp`` (a multiple of :data:`_RCHUNK`) >= D columns, those past D holding
    ``_KBIG``. The running minimum of right pixel ``xr`` sits at ``rk[W - 1 - xr + D]``
    (``rk``: (W + D + Dp,) int32), so that left pixel ``x`` updates the contiguous
    ``rk[j0 : j0 + Dp]``, ``j0 = W - 1 - x + min_d + D``."""
    W, Dp = K.shape
    rk[:] = _KBIG
    for x in range(W):
        if x - min_d < 0 or x - min_d - D >= W - 1:
            continue  # every right pixel of its range is outside the image
        j0 = W - 1 - x + min_d + D
        kx = K[x]  # 1-D slices of C-contiguous rows stay contiguous for numba (not K[x, a:b])
        for c in range(0, Dp, _RCHUNK):
            r = rk[j0 + c : j0 + c + _RCHUNK]
            kc = kx[c : c + _RCHUNK]
            for k in range(_RCHUNK):
                r[k] = min(r[k], kc[k])
    m = (1 << sh) - 1
    for xr in range(W):
        kk = rk[W - 1 - xr + D]
        if kk != _KBIG:
            right[y, xr] = np.float32(min_d + (kk & m))


#: sentinel of the int16 path costs: above every path cost, and ``_IBIG + P1`` fits in int16
_IBIG = 16383
#: largest ``max cost + P2`` of the integer kernels (one path's cost stays below it)
_IMAX_PATH = 16000


@nb.njit(cache=True, nogil=True, inline="always")
def _istep(c: np.ndarray, lp: np.ndarray, mp: int, p1: int, p2: int, lc: np.ndarray) -> int:
    """One int16 path step: ``lc[1:D+1]`` from the predecessor ``lp`` (its minimum ``mp``) and
    the costs ``c`` (D,); returns the new minimum. ``lp``/``lc``: (D+2,) padded with _IBIG."""
    D = c.shape[0]
    P1 = np.int16(p1)
    base = np.int16(mp + p2)
    m0 = np.int16(mp)
    nm = np.int16(_IBIG)
    for d in range(D):  # 16-bit lanes (D = 32 is one AVX-512 vector); min fused in
        a = np.int16(min(lp[d], lp[d + 2]) + P1)
        m = min(min(lp[d + 1], a), base)
        v = np.int16(np.int16(c[d]) + np.int16(m - m0))
        lc[d + 1] = v
        nm = min(nm, v)
    return nm


@nb.njit(cache=True, nogil=True, inline="always")
def _istart(c: np.ndarray, lc: np.ndarray) -> int:
    """First pixel of a path: ``lc[1:D+1] = c``; returns its minimum."""
    nm = np.int16(_IBIG)
    for d in range(c.shape[0]):
        v = np.int16(c[d])
        lc[d + 1] = v
        nm = min(nm, v)
    return nm


#: lanes of the 4-path sweeps' path costs: the disparities rounded up to this multiple, so that
#: LLVM's vector loops over them have no scalar remainder (with the scalar tail of 20
#: disparities, 16 + 4, the first sweep took 1.4x the CPU time it takes padded to 24)
_LANES = 8


@nb.njit(cache=True, nogil=True)
def _padded_lanes(D: int) -> int:
    """Lanes of the padded path costs for ``D`` disparities: ``D`` rounded up to a multiple of
    :data:`_LANES`, or ``D`` itself where that exceeds ``2 D`` (a pixel's padded read and write
    of ``Dq`` cells must stay within its own and the next pixel's ``2 D``)."""
    Dq = -(-D // _LANES) * _LANES
    return Dq if Dq <= 2 * D else D


@nb.njit(cache=True, nogil=True)
def _lane_floors(D: int, Dq: int) -> np.ndarray:
    """``(Dq,)`` int16 lower bounds of the padded path costs: the int16 minimum for the ``D``
    disparities (no bound), ``_IBIG`` past them (every path cost is below it: see
    :func:`_istep_padded`)."""
    floors = np.full(Dq, _IBIG, dtype=np.int16)
    floors[:D] = np.iinfo(np.int16).min
    return floors


@nb.njit(cache=True, nogil=True, inline="always")
def _istep_padded(
    c: np.ndarray, lp: np.ndarray, mp: int, p1: int, p2: int, lc: np.ndarray, floors: np.ndarray
) -> int:
    """:func:`_istep` over all ``Dq = lc.shape[0] - 2`` lanes of padded path costs, the same
    results: ``c`` holds ``Dq >= D`` costs (those past ``D`` belong to the next pixel), and
    the lanes past ``D`` are written ``_IBIG`` as the unpadded sentinel, by taking the maximum
    with ``floors`` (:func:`_lane_floors`; the int16 minimum for ``d < D`` leaves those lanes
    as they are). Past ``D`` the maximum is ``_IBIG`` because every lane's ``c + m - mp`` lies
    in ``[0, max cost + p2]``, below ``_IBIG``: ``m`` is at most ``mp + p2`` and at least
    ``mp``, every lane of ``lp`` being at least ``mp`` (its minimum, or ``_IBIG``). (A select
    on ``d < D`` compiled to int64 compares of the loop index, several times the work.)"""
    Dq = lc.shape[0] - 2
    P1 = np.int16(p1)
    base = np.int16(mp + p2)
    m0 = np.int16(mp)
    nm = np.int16(_IBIG)
    for d in range(Dq):  # a whole number of vectors
        a = np.int16(min(lp[d], lp[d + 2]) + P1)
        m = min(min(lp[d + 1], a), base)
        v = max(np.int16(np.int16(c[d]) + np.int16(m - m0)), floors[d])
        lc[d + 1] = v
        nm = min(nm, v)
    return nm


@nb.njit(cache=True, nogil=True)
def _isweep(
    C: np.ndarray,
    p1: int,
    p2: int,
    sign: int,
    diag: bool,
    S: np.ndarray,
    last: bool,
    keep: bool,
    min_d: int,
    uniq: float,
    mode: int,
    want_right: bool,
    out: tuple,
) -> None:
    """One integer sweep (``sign`` +1: top-left to bottom-right) of 2 or 4 paths, pixel by
    pixel with every path of the sweep in one loop.

    The first sweep writes its path sum into the uint16 ``S``; the ``last`` one (``sign``
    -1) adds its own paths to it and takes the winners of each pixel from the total at once
    (``out``: the buffers of :func:`.disparity._wta_buffers`), writing the total back into
    ``S`` only when ``keep``. The right-image winners are a running minimum along the
    diagonals ``xr = x - d`` of the total (ties to the smaller disparity, as the second-pass
    search of :func:`.disparity.right_disparity`)."""
    H, W, D = C.shape
    disp, idx, margin, unique, right, _, _ = out
    nd = 3 if diag else 1
    A = np.full((nd, W, D + 2), _IBIG, dtype=np.int16)  # previous row, per path
    B = np.full((nd, W, D + 2), _IBIG, dtype=np.int16)  # current row
    Am = np.zeros((nd, W), dtype=np.int16)
    Bm = np.zeros((nd, W), dtype=np.int16)
    Lh = np.full((2, D + 2), _IBIG, dtype=np.int16)  # horizontal path: previous, current
    sh = key_shift(D)
    Dp = -(-D // _RCHUNK) * _RCHUNK
    K = np.full((W, Dp), _KBIG, dtype=np.int32)  # keys of the current row (last sweep)
    rk = np.empty(W + D + Dp, dtype=np.int32)
    row = np.empty((4, W), dtype=np.int32)  # integer winners of the current row
    for iy in range(H):
        y = iy if sign > 0 else H - 1 - iy
        crow = C[y]
        srow = S[y]
        hm = 0
        for ix in range(W):
            x = ix if sign > 0 else W - 1 - ix
            c = crow[x]
            if iy == 0:
                for j in range(nd):
                    Bm[j, x] = _istart(c, B[j, x])
            else:
                Bm[0, x] = _istep(c, A[0, x], Am[0, x], p1, p2, B[0, x])
                if diag:
                    xp = x - sign
                    if 0 <= xp < W:
                        Bm[1, x] = _istep(c, A[1, xp], Am[1, xp], p1, p2, B[1, x])
                    else:
                        Bm[1, x] = _istart(c, B[1, x])
                    xp = x + sign
                    if 0 <= xp < W:
                        Bm[2, x] = _istep(c, A[2, xp], Am[2, xp], p1, p2, B[2, x])
                    else:
                        Bm[2, x] = _istart(c, B[2, x])
            cur = Lh[ix & 1]
            if ix == 0:
                hm = _istart(c, cur)
            else:
                hm = _istep(c, Lh[(ix & 1) ^ 1], hm, p1, p2, cur)
            s = srow[x]
            b0 = B[0, x]
            if not last:
                if diag:
                    b1 = B[1, x]
                    b2 = B[2, x]
                    for d in range(D):
                        s[d] = np.uint16(
                            np.uint16(cur[d + 1])
                            + np.uint16(b0[d + 1])
                            + np.uint16(b1[d + 1])
                            + np.uint16(b2[d + 1])
                        )
                else:
                    for d in range(D):
                        s[d] = np.uint16(np.uint16(cur[d + 1]) + np.uint16(b0[d + 1]))
                continue
            # key = total << sh | d: one min gives the winner and breaks ties to the smaller d
            kx = K[x]
            if diag:
                b1 = B[1, x]
                b2 = B[2, x]
                for d in range(D):
                    t = (
                        np.int32(s[d])
                        + np.int32(cur[d + 1])
                        + np.int32(b0[d + 1])
                        + np.int32(b1[d + 1])
                        + np.int32(b2[d + 1])
                    )
                    kx[d] = np.int32(t << sh) | np.int32(d)
            else:
                for d in range(D):
                    t = np.int32(s[d]) + np.int32(cur[d + 1]) + np.int32(b0[d + 1])
                    kx[d] = np.int32(t << sh) | np.int32(d)
            if keep:
                for d in range(D):
                    s[d] = np.uint16(kx[d] >> sh)
        if last:
            for x in range(W):  # winners of the completed row: independent pixels
                _wta_key_pixel(K[x], sh, x, row)  # padding keys are _KBIG: neutral
            _wta_row_finish(row, y, D, min_d, uniq, mode, disp, idx, margin, unique)
            if want_right:
                _right_key_row(K, D, min_d, sh, rk, y, right)
        A, B = B, A
        Am, Bm = Bm, Am


@nb.njit(cache=True, nogil=True)
def _isweep4_first(C: np.ndarray, p1: int, p2: int, S: np.ndarray) -> None:
    """:func:`_isweep` for 4 paths, first sweep (top-left to bottom-right): the horizontal
    and vertical path sums into ``S``. The direction and settings are fixed in the code: the
    general kernel's runtime direction and tests cost it 40 % more time here.

    The path costs have :func:`_padded_lanes` lanes: each pixel reads ``Dq`` costs from the
    flat volume and writes ``Dq`` sums into the flat ``S``, the cells past its ``D`` being the
    next pixel's, which are written after (in sweep order); the volume's last pixel, whose
    padding would lie past the arrays' end, takes the unpadded steps."""
    H, W, D = C.shape
    Dq = _padded_lanes(D)
    floors = _lane_floors(D, Dq)
    A = np.full((W, Dq + 2), _IBIG, dtype=np.int16)
    B = np.full((W, Dq + 2), _IBIG, dtype=np.int16)
    Am = np.zeros(W, dtype=np.int16)
    Bm = np.zeros(W, dtype=np.int16)
    Lh = np.full((2, Dq + 2), _IBIG, dtype=np.int16)
    cf = C.reshape(-1)
    sf = S.reshape(-1)
    for y in range(H):
        crow = C[y]
        srow = S[y]
        if y == 0:
            for x in range(W):
                Bm[x] = _istart(crow[x], B[x])
        else:
            Bm[0] = _istep(crow[0], A[0], Am[0], p1, p2, B[0])
        hm = _istart(crow[0], Lh[0])
        s = srow[0]
        for d in range(D):
            s[d] = np.uint16(np.uint16(Lh[0, d + 1]) + np.uint16(B[0, d + 1]))
        x_end = W if y < H - 1 else W - 1  # the last pixel unpadded
        for x in range(1, x_end):
            i = (y * W + x) * D
            c = cf[i : i + Dq]  # 1-D slices: contiguous loads (an offset index is not)
            if y > 0:
                Bm[x] = _istep_padded(c, A[x], Am[x], p1, p2, B[x], floors)
            cur = Lh[x & 1]
            hm = _istep_padded(c, Lh[(x & 1) ^ 1], hm, p1, p2, cur, floors)
            s = sf[i : i + Dq]
            b0 = B[x]
            for d in range(Dq):
                s[d] = np.uint16(np.uint16(cur[d + 1]) + np.uint16(b0[d + 1]))
        if x_end < W and W > 1:
            x = W - 1
            c = crow[x]
            if y > 0:
                Bm[x] = _istep(c, A[x], Am[x], p1, p2, B[x])
            cur = Lh[x & 1]
            hm = _istep(c, Lh[(x & 1) ^ 1], hm, p1, p2, cur)
            s = srow[x]
            b0 = B[x]
            for d in range(D):
                s[d] = np.uint16(np.uint16(cur[d + 1]) + np.uint16(b0[d + 1]))
        A, B = B, A
        Am, Bm = Bm, Am


@nb.njit(cache=True, nogil=True)
def _isweep4_last(
    C: np.ndarray,
    p1: int,
    p2: int,
    S: np.ndarray,
    keep: bool,
    min_d: int,
    uniq: float,
    mode: int,
    want_right: bool,
    out: tuple,
) -> None:
    """:func:`_isweep` for 4 paths, last sweep (bottom-right to top-left): totals with the
    first sweep's ``S``, winners and right-image winners of each row (same arguments as
    there), with the direction fixed in the code.

    The path costs and keys have :func:`_padded_lanes` lanes, as in :func:`_isweep4_first`:
    each pixel but a row's first (``x = W - 1``, unpadded) reads ``Dq`` costs and first-sweep
    sums from the flat arrays, those past its ``D`` the next pixel's, which only make padding
    lanes (path costs ``_IBIG``, keys ``_KBIG``)."""
    H, W, D = C.shape
    disp, idx, margin, unique, right, _, _ = out
    Dq = _padded_lanes(D)
    floors = _lane_floors(D, Dq)
    A = np.full((W, Dq + 2), _IBIG, dtype=np.int16)
    B = np.full((W, Dq + 2), _IBIG, dtype=np.int16)
    Am = np.zeros(W, dtype=np.int16)
    Bm = np.zeros(W, dtype=np.int16)
    Lh = np.full((2, Dq + 2), _IBIG, dtype=np.int16)
    cf = C.reshape(-1)
    sf = S.reshape(-1)
    lanes = np.arange(Dq).astype(np.int32)  # the keys' index bits (no int64 index vectors)
    kfloors = np.full(Dq, _KBIG, dtype=np.int32)
    kfloors[:D] = np.iinfo(np.int32).min
    sh = key_shift(D)
    Dp = -(-D // _RCHUNK) * _RCHUNK
    K = np.full((W, Dp), _KBIG, dtype=np.int32)
    rk = np.empty(W + D + Dp, dtype=np.int32)
    row = np.empty((4, W), dtype=np.int32)
    for iy in range(H):
        y = H - 1 - iy
        crow = C[y]
        srow = S[y]
        if iy == 0:
            for x in range(W):
                Bm[x] = _istart(crow[x], B[x])
        else:
            Bm[W - 1] = _istep(crow[W - 1], A[W - 1], Am[W - 1], p1, p2, B[W - 1])
        hm = _istart(crow[W - 1], Lh[0])
        s = srow[W - 1]
        kx = K[W - 1]
        b0 = B[W - 1]
        cur = Lh[0]
        for d in range(D):
            t = np.int32(s[d]) + np.int32(cur[d + 1]) + np.int32(b0[d + 1])
            kx[d] = np.int32(t << sh) | np.int32(d)
        for ix in range(1, W):  # x < W - 1: the padded reads stay inside the arrays
            x = W - 1 - ix
            i = (y * W + x) * D
            c = cf[i : i + Dq]
            if iy > 0:
                Bm[x] = _istep_padded(c, A[x], Am[x], p1, p2, B[x], floors)
            cur = Lh[ix & 1]
            hm = _istep_padded(c, Lh[(ix & 1) ^ 1], hm, p1, p2, cur, floors)
            s = sf[i : i + Dq]  # past D: the next pixel's sums, read and not used
            kx = K[x]
            b0 = B[x]
            for d in range(Dq):  # past D: _KBIG (kfloors), as K's own padding
                t = np.int32(s[d]) + np.int32(cur[d + 1]) + np.int32(b0[d + 1])
                kx[d] = max(np.int32(t << sh) | lanes[d], kfloors[d])
        if keep:
            for x in range(W):
                s = srow[x]
                kx = K[x]
                for d in range(D):
                    s[d] = np.uint16(kx[d] >> sh)
        for x in range(W):  # over the Dq lanes: those past them hold _KBIG too
            _wta_key_pixel(K[x][:Dq], sh, x, row)
        _wta_row_finish(row, y, D, min_d, uniq, mode, disp, idx, margin, unique)
        if want_right:
            _right_key_row(K, D, min_d, sh, rk, y, right)
        A, B = B, A
        Am, Bm = Bm, Am
