"""``--products``: a run writes only the per-pair products asked for, says so, and every later
stage that needs a missing product names it and the flag; a redo with other products is a
settings change."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from motionstereo.cli import main
from motionstereo.errors import InputError
from motionstereo.io.product_list import PRODUCTS, products_written, resolve_products
from motionstereo.pipeline.run import run_clip
from motionstereo.pipeline.writer import RunOutputs
from motionstereo.synth.truth import true_belt_geometry
from tests.helpers.reliability_clips import calibrated_clip

#: what a run with ``--products heights,foreground`` may write per pair
_SUBSET = ("heights", "foreground")


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return calibrated_clip(tmp_path_factory.mktemp("products"), 5)


@pytest.fixture(scope="module")
def full(clip: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("full") / "out"
    run_clip(clip / "clip.mp4", true_belt_geometry(clip), out)
    return out


def _pair_files(out: Path) -> set[str]:
    """The per-pair product files of a run folder (not the records)."""
    return {str(p.relative_to(out)) for p in out.glob("*/0000*.*")
            if p.parent.name != "pairs"}


def _only(tmp_path: Path, full: Path, product: str) -> Path:
    """A copy of ``full`` whose summary says only ``product`` was written."""
    import shutil

    copy = tmp_path / f"only_{product}"
    shutil.copytree(full, copy)
    summary = json.loads((copy / "summary.json").read_text())
    (copy / "summary.json").write_text(json.dumps({**summary, "products": [product]}))
    return copy


def test_resolve_products() -> None:
    assert resolve_products(None) == PRODUCTS
    assert resolve_products("all") == PRODUCTS
    assert resolve_products("clouds, heights") == ("heights", "clouds")  # in PRODUCTS order
    assert resolve_products(["heights", "clouds"], "none") == ("heights",)
    assert "clouds" not in resolve_products(None, "none")
    with pytest.raises(InputError, match=r"unknown product\(s\) 'height'.*heights,depth"):
        resolve_products("height,depth")
    with pytest.raises(InputError, match="twice"):
        resolve_products("heights,heights")
    with pytest.raises(InputError, match="no product"):
        resolve_products(" , ")
    with pytest.raises(InputError, match="--clouds objects contradicts"):
        resolve_products("heights", "objects")


@pytest.mark.slow
def test_a_run_writes_only_the_products_asked_for_and_says_so(clip: Path, full: Path,
                                                              tmp_path: Path) -> None:
    out = tmp_path / "out"
    geometry = true_belt_geometry(clip)
    summary = run_clip(clip / "clip.mp4", geometry, out,
                       outputs=RunOutputs(products=",".join(_SUBSET)))
    assert summary["complete"] and summary["pairs"] == 2
    assert summary["products"] == list(_SUBSET) == list(products_written(out))
    assert summary["clouds"]["mode"] == "none"  # no cloud written: none claimed
    assert json.loads((full / "summary.json").read_text())["products"] == list(PRODUCTS)
    files = _pair_files(out)
    assert files == {f for f in _pair_files(full) if f.split("/")[0] in ("height_mm",
                                                                         "foreground")}
    assert not (out / "colour").exists() and not (out / "clouds").exists()
    record = json.loads((out / "pairs" / "000000.json").read_text())
    assert sorted(record["files"]) == sorted(f for f in files if "000000" in f)
    # what is written is what a full run writes, and the objects are measured the same
    for rel in files:
        assert (out / rel).read_bytes() == (full / rel).read_bytes(), rel
    assert (out / "objects.csv").read_bytes() == (full / "objects.csv").read_bytes()
    np.testing.assert_array_equal(np.load(out / "height_mm" / "000001.npy"),
                                  np.load(full / "height_mm" / "000001.npy"))

    # the stages after the run: a one-line error naming the product and the flag
    from motionstereo.api import Reconstruction
    from motionstereo.export import export_coco, export_ply_objects
    from motionstereo.reconstruct.model_files import build_object_models
    from motionstereo.report import write_report

    with pytest.raises(InputError, match=r"models stage needs the product\(s\) colour,"
                       r"confidence, which --products heights,foreground leaves out"):
        build_object_models(out)
    with pytest.raises(InputError, match=r"export coco needs the product\(s\) colour.*"
                       "--products"):
        export_coco(out)
    with pytest.raises(InputError, match=r"no clouds \(the run was made with --products "
                       r"heights,foreground\)"):
        export_ply_objects(out)
    rec = Reconstruction.open(out)
    assert rec.pair(0).height_mm.shape == rec.pair(0).foreground.shape
    assert rec.pair(0).validity is None
    with pytest.raises(InputError, match=r"colour/000000 needs the product\(s\) colour.*"
                       "--products"):
        rec.pair(0).colour_rgb  # noqa: B018
    from motionstereo.evaluate.reconstruction import evaluate_run

    only_colour = _only(tmp_path, full, "colour")
    with pytest.raises(InputError, match=r"evaluate needs the product\(s\) heights,"
                       "foreground, which --products colour leaves out"):
        evaluate_run(only_colour, clip)
    page = write_report(out).read_text()
    assert "products written" in page and "not written, by --products: depth" in page


@pytest.mark.slow
def test_a_redo_with_other_products_is_a_settings_change(clip: Path, full: Path,
                                                         tmp_path: Path) -> None:
    import shutil

    out = tmp_path / "out"
    shutil.copytree(full, out)
    geometry = true_belt_geometry(clip)
    summary = run_clip(clip / "clip.mp4", geometry, out,
                       outputs=RunOutputs(products=["heights", "foreground"]))
    assert summary["pairs_matched_this_run"] == 2  # redone, not kept with other products
    assert _pair_files(out) == {f for f in _pair_files(full)
                                if f.split("/")[0] in ("height_mm", "foreground")}
    again = run_clip(clip / "clip.mp4", geometry, out,
                     outputs=RunOutputs(products="foreground,heights", png_compression=9))
    assert again["pairs_matched_this_run"] == 0  # the same products: resumed
    assert again["outputs"] == {"png_compression": 9}  # no result depends on the level
    assert summary["outputs"] == {"png_compression": {"colour": 0, "maps": 1}}
    back = run_clip(clip / "clip.mp4", geometry, out)  # all again: redone, all written
    assert back["pairs_matched_this_run"] == 2 and back["products"] == list(PRODUCTS)
    assert _pair_files(out) == _pair_files(full)
    # without the foreground (the track ids) a kept pair could not carry its tracks on
    run_clip(clip / "clip.mp4", geometry, out, outputs=RunOutputs(products="heights"))
    assert run_clip(clip / "clip.mp4", geometry, out, outputs=RunOutputs(
        products="heights"))["pairs_matched_this_run"] == 2


def test_the_models_need_their_products_before_the_run_starts(clip: Path,
                                                              tmp_path: Path,
                                                              capsys) -> None:
    import motionstereo

    out = tmp_path / "out"
    with pytest.raises(InputError, match=r"the models stage needs the product\(s\) "
                       r"foreground,colour,confidence.*--products heights.*models=False"):
        motionstereo.reconstruct(clip / "clip.mp4", camera=clip / "camera.yaml",
                                 belt=clip / "belt.yaml", out=out, products="heights")
    assert not out.exists()  # refused before anything was written
    args = ["run", str(clip / "clip.mp4"), "--camera", str(clip / "camera.yaml"), "--belt",
            str(clip / "belt.yaml"), "--out", str(out)]
    assert main([*args, "--products", "heights"]) == 1
    err = capsys.readouterr().err
    assert "--no-models" in err and "--products" in err and "Traceback" not in err
    assert main([*args, "--products", "heights,bogus", "--no-models"]) == 1
    assert "unknown product(s) 'bogus'" in capsys.readouterr().err


@pytest.mark.slow
def test_a_binocular_run_takes_products_too(tmp_path: Path) -> None:
    from motionstereo.pipeline.run_binocular import run_binocular
    from motionstereo.synth import load_scene, render_clip
    from motionstereo.synth.truth import true_rig

    folder = tmp_path / "bino"
    render_clip(load_scene("binocular", {"frames": 2, "camera": {
        "image_size": [640, 360], "focal_px": [500.0, 500.0],
        "principal_point_px": [320.9, 178.65], "motion_blur_samples": 1}}), folder)
    out = tmp_path / "out"
    summary = run_binocular(folder / "left.mp4", folder / "right.mp4", true_rig(folder),
                            true_belt_geometry(folder), out, products="heights,clouds",
                            clouds="objects")
    assert summary["products"] == ["heights", "clouds"]
    assert summary["clouds"]["mode"] == "objects"
    assert {p.parent.name for p in out.glob("*/00000*.*")} == {"height_mm", "clouds", "pairs"}
    assert summary["objects_found"] == 2  # the pyramid, in each pair
    with pytest.raises(InputError, match="segmentation 'masks'"):
        run_binocular(folder / "left.mp4", folder / "right.mp4", true_rig(folder),
                      true_belt_geometry(folder), tmp_path / "masks", segmentation="masks")
