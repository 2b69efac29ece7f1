"""``--png-compression``: the product PNGs' zlib level changes their bytes, never their pixels.

The default stores the colour frame (zlib buys it only 1.8x, for 9x the time) and compresses
the maps at level 1; an explicit level applies to every PNG. Fast: the writer is called on
small arrays, no clip is run (the resume across levels is in
``tests/reliability/test_products_flag.py``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.pipeline.cli import add_arguments
from motionstereo.pipeline.products import (
    HEIGHT_PNG,
    ProductWriter,
    decode_product_png,
    png_params,
)
from motionstereo.pipeline.run_binocular import BinocularConfig
from motionstereo.pipeline.writer import RunOutputs
from motionstereo.reconstruct.reproject import Reconstruction as Rec

_PNGS = ("colour", "height_mm", "depth_mm", "confidence", "foreground", "validity")


def _write(out: Path, level: int | None) -> dict[str, Path]:
    """One pair's products (a textured frame, smooth maps with holes) written at ``level``;
    the PNG of each product."""
    rng = np.random.default_rng(3)
    h, w = 90, 120
    height = np.full((h, w), 0.5, np.float32)
    height[30:60, 40:90] = np.linspace(10.0, 80.0, 50, dtype=np.float32)
    height[:6] = np.nan
    xyz = np.dstack([*np.mgrid[0:h, 0:w].astype(np.float32)[::-1], height])
    ramp = np.add.outer(np.arange(h), np.arange(w))[:, :, None] + np.array([0, 40, 80])
    colour = (ramp + rng.integers(0, 8, (h, w, 3))).astype(np.uint8)  # a noisy ramp
    labels = np.zeros((h, w), np.uint16)
    labels[30:60, 40:90] = 3
    validity = np.where(np.isfinite(height), 0, 5).astype(np.uint8)
    writer = ProductWriter(out, png_compression=level)
    writer.write_arrays(0, Rec(height, height + 900.0, xyz), np.full((h, w), 0.75, np.float32),
                        colour, labels, [], record={}, validity=validity)
    return {p: out / p / "000000.png" for p in _PNGS}


def test_every_level_keeps_the_pixels_and_text_and_level_0_stores(tmp_path: Path) -> None:
    written = {level: _write(tmp_path / f"level-{level}", level) for level in (None, 0, 1, 9)}
    for product in _PNGS:
        pixels = [cv2.imread(str(files[product]), cv2.IMREAD_UNCHANGED)
                  for files in written.values()]
        for other in pixels[1:]:
            np.testing.assert_array_equal(other, pixels[0], err_msg=product)
    for files in written.values():  # the encoding's text chunks at every level
        heights, encoding = decode_product_png(files["height_mm"], expect=HEIGHT_PNG)
        assert encoding == HEIGHT_PNG and np.isnan(heights[:6]).all()
        assert np.allclose(heights[30:60, 40:90], np.linspace(10.0, 80.0, 50), atol=0.05)
    size = {level: {p: f.stat().st_size for p, f in files.items()}
            for level, files in written.items()}
    raw_colour = 90 * 120 * 3
    # level 0 stores every image; the default stores the colour frame and compresses the
    # maps as level 1 does (the same bytes)
    assert size[0]["colour"] > raw_colour and size[None]["colour"] == size[0]["colour"]
    assert size[9]["colour"] <= size[1]["colour"] < size[0]["colour"] / 1.5
    for product in _PNGS[1:]:
        assert size[None][product] == size[1][product] < size[0][product] / 4, product
        assert written[None][product].read_bytes() == written[1][product].read_bytes()
        assert size[9][product] <= size[1][product], product


def test_levels_are_checked_where_they_are_given() -> None:
    for bad in (10, -1, 1.5, True, "3"):
        with pytest.raises(InputError, match="--png-compression must be an integer 0-9"):
            RunOutputs(png_compression=bad)  # type: ignore[arg-type]
        with pytest.raises(InputError, match="--png-compression"):
            BinocularConfig(png_compression=bad)  # type: ignore[arg-type]
        with pytest.raises(InputError, match="--png-compression"):
            png_params(bad)  # type: ignore[arg-type]
    assert RunOutputs(products=["heights", "colour"]).products == ("heights", "colour")
    assert RunOutputs().record() == {"png_compression": {"colour": 0, "maps": 1}}
    assert RunOutputs(png_compression=6).record() == {"png_compression": 6}
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert parser.parse_args(["--out", "o", "--png-compression", "0"]).png_compression == 0
    assert parser.parse_args(["--out", "o"]).png_compression is None
    with pytest.raises(SystemExit):
        parser.parse_args(["--out", "o", "--png-compression", "10"])
