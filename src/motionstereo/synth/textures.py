"""Textures for the renderer: luminance images over a surface's own millimetre coordinates.

A :class:`Texture` is a float32 luminance image in [0, 1] with a texel size in mm and an
origin; sampling maps surface coordinates (mm) to texels and samples bilinearly with
``cv2.remap`` (periodic or clamped). Colour comes from a per-surface RGB tint.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import cv2
import numpy as np

from motionstereo.errors import InputError


@dataclass(frozen=True)
class Texture:
    """A luminance texture laid on a surface.

    Attributes:
        image: ``(rows, cols)`` float32 luminance in [0, 1]; rows run along surface y.
        texel_mm: size of one texel in mm.
        origin_mm: surface coordinate ``(x, y)`` of texel (0, 0)'s centre.
        periodic: wrap around (belts, patterns) or clamp to ``border`` (boards, markers).
        border: luminance outside a non-periodic texture.
        tint: RGB multiplier in [0, 1].
    """

    image: np.ndarray
    texel_mm: float
    origin_mm: tuple[float, float] = (0.0, 0.0)
    periodic: bool = True
    border: float = 1.0
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def sample(self, x_mm: np.ndarray, y_mm: np.ndarray) -> np.ndarray:
        """Bilinear luminance at surface coordinates ``(x_mm, y_mm)`` (any equal shapes)."""
        shape = np.shape(x_mm)
        map_x = ((np.ravel(x_mm) - self.origin_mm[0]) / self.texel_mm).astype(np.float32)
        map_y = ((np.ravel(y_mm) - self.origin_mm[1]) / self.texel_mm).astype(np.float32)
        n = map_x.size
        if n == 0:
            return np.zeros(shape, np.float32)
        # cv2.remap wants 2-D maps with sides below 32767: lay the samples out 1024 wide
        width = 1024
        rows = -(-n // width)
        pad = rows * width - n
        map_x = np.pad(map_x, (0, pad)).reshape(rows, width)
        map_y = np.pad(map_y, (0, pad)).reshape(rows, width)
        border = cv2.BORDER_WRAP if self.periodic else cv2.BORDER_CONSTANT
        out = cv2.remap(
            self.image,
            map_x,
            map_y,
            cv2.INTER_LINEAR,
            borderMode=border,
            borderValue=float(self.border),
        )
        return out.ravel()[:n].reshape(shape)


#: noise images already made in this process, by their arguments and the generator's state
#: before: ``key -> (image, state after)``; bounded by :data:`_NOISE_CACHE_BYTES`
_noise_cache: OrderedDict[str, tuple[np.ndarray, dict]] = OrderedDict()
_NOISE_CACHE_BYTES = 256 * 2**20


def noise_image(
    rows: int,
    cols: int,
    *,
    rng: np.random.Generator,
    feature_texels: float,
    contrast: float,
    mean: float,
    octaves: int = 3,
) -> np.ndarray:
    """Periodic band-limited noise (sum of blurred white noise at doubling scales).

    Args:
        rows, cols: image size in texels.
        rng: random generator (the scene seed makes textures reproducible).
        feature_texels: size of the finest blobs, in texels.
        contrast: standard deviation of the luminance.
        mean: mean luminance.
        octaves: number of scales added.

    Returns:
        ``(rows, cols)`` float32 in [0, 1], seamless when tiled.
    """
    if rows < 8 or cols < 8:
        raise InputError(f"texture too small: {rows}x{cols} texels")
    # a clip's textures are drawn the same way whenever its scene is rendered again (tests
    # render one preset many times): the same arguments and generator state give the same
    # image, and the generator is left where drawing it would have left it
    key = repr((rows, cols, feature_texels, contrast, mean, octaves, rng.bit_generator.state))
    if key in _noise_cache:
        _noise_cache.move_to_end(key)
        image, state_after = _noise_cache[key]
        rng.bit_generator.state = state_after
        return image.copy()
    image = _draw_noise(rows, cols, rng=rng, feature_texels=feature_texels,
                        contrast=contrast, mean=mean, octaves=octaves)
    _noise_cache[key] = (image.copy(), rng.bit_generator.state)
    while sum(im.nbytes for im, _ in _noise_cache.values()) > _NOISE_CACHE_BYTES:
        _noise_cache.popitem(last=False)
    return image


def _draw_noise(rows: int, cols: int, *, rng: np.random.Generator, feature_texels: float,
                contrast: float, mean: float, octaves: int) -> np.ndarray:
    """:func:`noise_image` without the memo."""
    total = np.zeros((rows, cols), np.float32)
    for octave in range(octaves):
        sigma = feature_texels * (2**octave) / 2.0
        white = rng.standard_normal((rows, cols)).astype(np.float32)
        blurred = _blur(white, sigma, periodic=True)
        blurred /= blurred.std() + 1e-12
        total += blurred * (0.6**octave)
    total /= total.std() + 1e-12
    return np.clip(mean + contrast * total, 0.0, 1.0).astype(np.float32)


def modular_belt_image(
    rows: int,
    cols: int,
    *,
    texel_mm: float,
    pitch_mm: tuple[float, float],
    opening_mm: tuple[float, float],
    opening_depth: float,
    wear: np.ndarray,
) -> np.ndarray:
    """A plastic modular belt: a regular grid of dark openings (``opening_mm`` every
    ``pitch_mm``, along and across the travel), over ``wear`` (the belt's own faint
    marks: a luminance image of the same size).

    The grid repeats exactly every pitch, so the belt looks the same after a travel of any
    whole number of pitches: only the wear tells them apart.

    Args:
        rows, cols: image size in texels (across, along the travel).
        texel_mm: texel size, mm.
        pitch_mm: the grid's period along and across the travel, mm.
        opening_mm: an opening's size along and across, mm (less than the pitch).
        opening_depth: how much darker an opening is (0-1: its luminance times ``1 -
            opening_depth``).
        wear: ``(rows, cols)`` float32 luminance in [0, 1].

    Returns:
        ``(rows, cols)`` float32 in [0, 1].
    """
    if wear.shape != (rows, cols):
        raise InputError(f"wear {wear.shape} must be the belt's {rows}x{cols} texels")
    along = (np.arange(cols) + 0.5) * texel_mm % pitch_mm[0] < opening_mm[0]
    across = (np.arange(rows) + 0.5) * texel_mm % pitch_mm[1] < opening_mm[1]
    openings = (across[:, None] & along[None, :]).astype(np.float32)
    openings = _blur(openings, 0.5, periodic=True)  # the openings' edges, not one texel sharp
    return np.clip(wear * (1.0 - opening_depth * openings), 0.0, 1.0).astype(np.float32)


def prefilter(image: np.ndarray, sigma_texels: float, *, periodic: bool) -> np.ndarray:
    """Blur a texture to the footprint of one pixel, so point sampling does not alias."""
    if sigma_texels <= 0.3:
        return image
    return _blur(image, sigma_texels, periodic=periodic)


def _blur(image: np.ndarray, sigma: float, *, periodic: bool) -> np.ndarray:
    """Gaussian blur; ``periodic`` wraps around (seamless tiles)."""
    if not periodic:
        return cv2.GaussianBlur(image, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    pad = min(int(np.ceil(4 * sigma)) + 1, min(image.shape) - 1)
    padded = cv2.copyMakeBorder(image, pad, pad, pad, pad, cv2.BORDER_WRAP)
    blurred = cv2.GaussianBlur(padded, (0, 0), sigma)
    return blurred[pad:-pad, pad:-pad]


def chessboard_image(
    inner_corners: tuple[int, int], square_mm: float, texel_mm: float, margin_squares: float = 1.0
) -> tuple[np.ndarray, tuple[float, float], np.ndarray]:
    """A printed chessboard with a white margin.

    The board's coordinate frame has its origin at the centre of the board; inner corner
    ``(i, j)`` (i along x, j along y) sits at ``((i - (nx-1)/2) * s, (j - (ny-1)/2) * s)``.

    Returns:
        ``(image, origin_mm, corners_mm)`` where ``corners_mm`` is ``(nx*ny, 2)`` in OpenCV's
        order (row by row of the pattern, x fastest).
    """
    nx, ny = inner_corners
    if nx < 2 or ny < 2:
        raise InputError(f"chessboard needs at least 2x2 inner corners, got {inner_corners}")
    squares_x, squares_y = nx + 1, ny + 1
    width = (squares_x + 2 * margin_squares) * square_mm
    height = (squares_y + 2 * margin_squares) * square_mm
    cols = round(width / texel_mm)
    rows = round(height / texel_mm)
    # texel centres in board mm coordinates
    xs = (np.arange(cols) + 0.5) * texel_mm - width / 2
    ys = (np.arange(rows) + 0.5) * texel_mm - height / 2
    gx = np.floor(xs / square_mm + squares_x / 2)
    gy = np.floor(ys / square_mm + squares_y / 2)
    inside_x = (gx >= 0) & (gx < squares_x)
    inside_y = (gy >= 0) & (gy < squares_y)
    black = ((gx[None, :] + gy[:, None]) % 2 == 0) & inside_x[None, :] & inside_y[:, None]
    image = np.where(black, 0.06, 0.94).astype(np.float32)
    origin = (float(xs[0]), float(ys[0]))
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    corners = np.stack(
        [(i.ravel() - (nx - 1) / 2) * square_mm, (j.ravel() - (ny - 1) / 2) * square_mm], axis=1
    )
    return image, origin, corners


def aruco_marker_image(dictionary_name: str, marker_id: int, side_texels: int) -> np.ndarray:
    """Luminance image (black 0.05 / white 0.95) of one ArUco marker, border included."""
    try:
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary_name))
    except AttributeError:
        raise InputError(f"unknown ArUco dictionary {dictionary_name!r}") from None
    bits = cv2.aruco.generateImageMarker(dictionary, int(marker_id), 64)
    img = cv2.resize(bits, (side_texels, side_texels), interpolation=cv2.INTER_NEAREST)
    return np.where(img > 127, 0.95, 0.05).astype(np.float32)
