"""``OUT/report.html`` of a real run: self-contained, its numbers those of the run's files,
its text escaped, what a run lacks said plainly, and a report that cannot be made never
failing the command that finished."""

from __future__ import annotations

import base64
import html
import json
import logging
import os
import shutil
import socket
import sys
from pathlib import Path

import numpy as np
import pytest

from motionstereo.cli import main
from motionstereo.errors import InputError
from motionstereo.io.ply import read_ply
from motionstereo.report import ReportLimits, report_after_run, write_report
from motionstereo.report.html import EMPTY_CELL
from motionstereo.report.viewer import subsample
from tests.helpers.report_page import Page
from tests.helpers.report_runs import HOSTILE_NAME, ReportRun, linked_copy, read_csv, rewrite

pytestmark = pytest.mark.slow  # the session's run (~30 s on 2 CPUs) comes with the first


def _refs(page: Page) -> list[tuple[str, str, str]]:
    """Every (tag, attribute, value) that could load something."""
    return [(e.tag, k, v) for e in page.elements for k, v in e.attrs.items()
            if k in ("src", "href", "srcset", "data", "poster", "action", "background")]


def test_the_run_writes_a_self_contained_report(report_run: ReportRun) -> None:
    path = report_run.out / "report.html"
    assert path.is_file()
    page = Page.read(path)
    refs = _refs(page)
    images = [v for t, k, v in refs if t == "img"]
    assert len(images) >= 6  # belt motion, pairs, maps, sizes, length-frequency, views
    for tag, attr, value in refs:
        assert value.startswith(("data:image/png;base64,", "data:image/jpeg;base64,", "#")), (
            f"<{tag} {attr}={value[:60]!r}> is not embedded")
    text = path.read_text(encoding="utf-8")
    for needle in ("http://", "https://", "//cdn", "<link", "@import", "url("):
        assert needle not in text, needle
    scripts = [e for e in page.elements if e.tag == "script"]
    assert scripts and all("src" not in s.attrs for s in scripts)
    # a few MB at most; this 640x360 run: about 1.5 MB
    assert path.stat().st_size < 4e6


def test_the_track_table_is_tracks_csv(report_run: ReportRun) -> None:
    page = Page.read(report_run.out / "report.html")
    header, rows = page.table("tracks-table")
    csv_header, csv_rows = read_csv(report_run.out / "tracks.csv")
    assert header == csv_header
    assert len(rows) == len(csv_rows) == 3  # box, fish, pyramid
    for row, expected in zip(rows, csv_rows, strict=True):
        for column in csv_header:
            cell, value = row[column], expected[column]
            if value == "":
                assert cell == EMPTY_CELL, (column, cell)
            elif value in ("True", "False"):  # resting_on_belt
                assert cell == value, (column, cell, value)
            else:
                assert cell == value and float(cell) == float(value), (column, cell, value)
    # and the per-pair table is pairs.csv, less its timings
    header, rows = page.table("pairs-table")
    csv_header, csv_rows = read_csv(report_run.out / "pairs.csv")
    assert header == [c for c in csv_header if c != "match_s"]
    assert len(rows) == len(csv_rows) > 0
    for row, expected in zip(rows, csv_rows, strict=True):
        assert {k: (v if v != EMPTY_CELL else "") for k, v in row.items()} == {
            k: v for k, v in expected.items() if k != "match_s"}


def test_dropped_frames_are_counted_from_frames_csv(report_run: ReportRun) -> None:
    page = Page.read(report_run.out / "report.html")
    _, frames = read_csv(report_run.out / "frames.csv")
    dropped = sum(int(r["dropped"]) for r in frames)
    assert dropped > 0  # the recorder of this clip drops frames
    counts = page.by_id("motion-counts")
    assert counts is not None and int(counts.attrs["data-dropped"]) == dropped
    assert int(counts.attrs["data-frames-with-drops"]) == sum(int(r["dropped"]) > 0
                                                              for r in frames)
    attention = page.by_id("attention")
    assert attention is not None and f"dropped {dropped} frame(s)" in attention.text


def _decode(dataset: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    q = np.frombuffer(base64.b64decode(dataset["xyz"]), "<i2").reshape(-1, 3)
    xyz = q * dataset["scale"] + np.asarray(dataset["centre"])
    rgb = np.frombuffer(base64.b64decode(dataset["rgb"]), np.uint8).reshape(-1, 3)
    emph = (np.frombuffer(base64.b64decode(dataset["emph"]), np.uint8).astype(bool)
            if dataset["emph"] else None)
    return xyz, rgb, emph


def test_the_viewer_holds_every_model_and_a_cloud(report_run: ReportRun) -> None:
    out = report_run.out
    datasets = Page.read(out / "report.html").viewer_data()
    _, tracks = read_csv(out / "tracks.csv")
    model_files = sorted((out / "models").glob("*.ply"))
    models = [d for d in datasets if d["kind"] == "model"]
    clouds = [d for d in datasets if d["kind"] == "cloud"]
    assert len(models) == len(model_files) == sum(int(t["model_points"]) > 0 for t in tracks)
    assert len(clouds) == 1
    limits = ReportLimits()
    for dataset, path in zip(models, model_files, strict=True):
        ply = read_ply(path)
        track = int(path.stem)
        assert dataset["label"].startswith(f"object {track}:")
        assert dataset["total"] == len(ply["xyz_mm"])
        keep = subsample(len(ply["xyz_mm"]), limits.model_points, seed=track)
        xyz, rgb, _ = _decode(dataset)
        assert dataset["n"] == len(keep) == len(xyz) <= limits.model_points
        # the model's own points, to the quantisation step
        np.testing.assert_allclose(xyz, ply["xyz_mm"][keep], atol=dataset["scale"])
        np.testing.assert_array_equal(rgb, ply["colour_rgb"][keep])
    # the cloud: objects emphasised (they stand above the belt), the belt thinned
    xyz, _, emph = _decode(clouds[0])
    assert emph is not None and emph.any() and (~emph).any()
    assert np.median(xyz[emph, 2]) > 10.0 and np.abs(np.median(xyz[~emph, 2])) < 2.0
    assert (~emph).sum() <= limits.cloud_belt_points


def test_text_from_files_is_escaped(report_run: ReportRun, tmp_path: Path) -> None:
    out = linked_copy(report_run.out, tmp_path / HOSTILE_NAME)
    hostile = "</script><script>document.title='pwned'</script><u onmouseover=x>"
    summary = json.loads((out / "summary.json").read_text())
    summary["warnings"] = [f"warning {hostile}"]
    summary["notes"] = [f"note {hostile}"]
    summary["config"]["preset"] = hostile
    summary["inputs"]["camera"] = f"/tmp/{hostile}/camera.yaml"
    rewrite(out / "summary.json", json.dumps(summary))
    path = write_report(out)
    text = path.read_text(encoding="utf-8")
    assert hostile not in text and HOSTILE_NAME not in text
    assert "&lt;/script&gt;&lt;script&gt;document.title=&#x27;pwned&#x27;" in text
    page = Page.read(path)
    # as a browser parses it: our three scripts only, no element from the files
    assert [e.attrs.get("id", "") for e in page.elements
            if e.tag == "script"] == ["", "viewer-data", ""]
    assert not [e for e in page.elements if e.tag == "u"
                or any(k.startswith("on") for k in e.attrs)]
    attention = page.by_id("attention")
    assert attention is not None and f"warning {hostile}" in attention.text
    assert f"note {hostile}" in attention.text
    # the folder's name shows as the text it is
    assert any(HOSTILE_NAME in e.text for e in page.elements if e.attrs.get("class") == "path")


def test_the_same_products_make_the_same_page(report_run: ReportRun, tmp_path: Path) -> None:
    out = linked_copy(report_run.out, tmp_path / "copy")
    page = write_report(out).read_bytes()
    assert write_report(out, path=tmp_path / "again.html").read_bytes() == page
    # another folder with the same products: the same page but for the folder's name
    original = (report_run.out / "report.html").read_bytes()
    assert page.replace(str(out.resolve()).encode(), b"OUT") == original.replace(
        html.escape(str(report_run.out.resolve())).encode(), b"OUT")


def test_a_run_without_models_says_so(report_run: ReportRun, tmp_path: Path) -> None:
    out = linked_copy(report_run.out, tmp_path / "no-models")
    for name in ("tracks.csv", "tracks.json"):
        (out / name).unlink()
    shutil.rmtree(out / "models")
    shutil.rmtree(out / "views")
    page = Page.read(write_report(out))
    attention = page.by_id("attention")
    assert attention is not None and int(attention.attrs["data-absent"]) >= 1
    assert "no tracks.csv and no fused models" in attention.text
    assert "motionstereo models OUT" in attention.text
    assert page.by_id("tracks-table") is None and page.by_id("no-tracks") is not None
    datasets = page.viewer_data()
    assert [d["kind"] for d in datasets] == ["cloud"]  # the pair's cloud is still there
    # without clouds either: the viewer says there is nothing to show
    shutil.rmtree(out / "clouds")
    page = Page.read(write_report(out))
    attention = page.by_id("attention")
    assert "no point clouds" in attention.text and "nothing to show in 3D" in attention.text
    assert page.by_id("viewer-data") is None


def test_a_binocular_run_says_what_it_does_not_measure(report_run: ReportRun,
                                                        tmp_path: Path) -> None:
    """The files of a binocular run: no frames.csv, no tracks or models, its summary's mode
    and clips (the run itself is tested in tests/pipeline)."""
    out = linked_copy(report_run.out, tmp_path / "binocular")
    for name in ("frames.csv", "tracks.csv", "tracks.json"):
        (out / name).unlink()
    shutil.rmtree(out / "models")
    shutil.rmtree(out / "views")
    summary = json.loads((out / "summary.json").read_text())
    summary = {"mode": "binocular", "left": "left.mp4", "right": "right.mp4",
               "baseline_mm": 62.0, "pairing": "by frame index", "notes": [],
               **{k: summary[k] for k in ("pairs", "objects_found", "complete")}}
    rewrite(out / "summary.json", json.dumps(summary))
    page = Page.read(write_report(out))
    attention = page.by_id("attention")
    assert "a binocular run does not measure it (no frames.csv)" in attention.text
    assert "the models stage needs a monocular run" in attention.text
    assert page.by_id("motion-counts") is None and page.by_id("fig-track-sizes") is None
    assert any(e.tag == "header" and "binocular \u00b7" in e.text for e in page.elements)
    assert page.table("objects-table")[1]  # the per-pair measurements are there
    assert [d["kind"] for d in page.viewer_data()] == ["cloud"]


def test_a_run_without_pairs_says_so(report_run: ReportRun, tmp_path: Path) -> None:
    out = tmp_path / "no-pairs"
    # a baseline the clip's belt travel never reaches: no pair, a finished run all the same
    assert main(["run", *report_run.cli_inputs(), "--out", str(out),
                 "--baseline-mm", "2000"]) == 0
    page = Page.read(out / "report.html")
    attention = page.by_id("attention")
    assert attention is not None and "no stereo pair was made" in attention.text
    assert "no pair: the belt moved" in attention.text  # the run's own note
    assert page.by_id("tracks-table") is None and page.by_id("viewer-data") is None


def test_report_command(report_run: ReportRun, tmp_path: Path,
                        capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "elsewhere.html"
    assert main(["report", str(report_run.out), "--output", str(target)]) == 0
    assert "report ->" in capsys.readouterr().err
    assert Page.read(target).table("tracks-table")[1]
    # no finished run there: one line naming summary.json
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["report", str(empty)]) == 1
    err = capsys.readouterr().err
    assert "no summary.json" in err and "Traceback" not in err
    assert main(["report", str(tmp_path / "missing")]) == 1
    assert "run folder not found" in capsys.readouterr().err
    # a folder another process writes (its lock names it) is not read half-made
    busy = linked_copy(report_run.out, tmp_path / "busy")
    (busy / ".lock").write_text(json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                            "command": "run", "started": "now"}))
    assert main(["report", str(busy)]) == 1
    err = capsys.readouterr().err
    assert "motionstereo report: error:" in err and "run" in err and "Traceback" not in err
    assert not (busy / "report.html").exists()


@pytest.fixture
def no_matplotlib(monkeypatch: pytest.MonkeyPatch) -> None:
    """matplotlib as if it were not installed (an import of it raises ImportError)."""
    for name in [m for m in sys.modules if m.split(".")[0] == "matplotlib"]:
        monkeypatch.delitem(sys.modules, name)
    for name in ("matplotlib", "matplotlib.backends.backend_agg", "matplotlib.figure"):
        monkeypatch.setitem(sys.modules, name, None)


def test_without_matplotlib_the_command_fails_and_the_run_warns(
    report_run: ReportRun, tmp_path: Path, no_matplotlib: None,
    capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture,
) -> None:
    out = linked_copy(report_run.out, tmp_path / "run")
    assert main(["report", str(out)]) == 1
    err = capsys.readouterr().err
    assert "needs matplotlib" in err and "motionstereo[report]" in err
    assert "Traceback" not in err and not (out / "report.html").exists()
    with caplog.at_level(logging.WARNING, logger="motionstereo.report"):
        assert report_after_run(out) is None
    warnings = [r for r in caplog.records if r.name == "motionstereo.report"]
    assert len(warnings) == 1 and "report skipped: matplotlib is not installed" in (
        warnings[0].getMessage())
    # the models command finishes (its work already done) and only warns
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="motionstereo.report"):
        assert main(["models", str(out)]) == 0
    assert not (out / "report.html").exists()
    assert [r.getMessage()[:14] for r in caplog.records
            if r.name == "motionstereo.report"] == ["report skipped"]


def test_a_failing_report_is_one_warning_naming_the_reason(
    report_run: ReportRun, tmp_path: Path, caplog: pytest.LogCaptureFixture,
) -> None:
    out = linked_copy(report_run.out, tmp_path / "damaged")
    (out / "tracks.csv").unlink()
    (out / "tracks.csv").write_bytes(b"track_id,pairs\n\xff\xfe,1\n")
    with pytest.raises(InputError, match=r"tracks\.csv: not UTF-8"):
        write_report(out)
    with caplog.at_level(logging.WARNING, logger="motionstereo.report"):
        assert report_after_run(out) is None
    (record,) = [r for r in caplog.records if r.name == "motionstereo.report"]
    assert record.getMessage().startswith("report not written: InputError: ")
    assert "tracks.csv: not UTF-8" in record.getMessage()
    assert "\n" not in record.getMessage()


def test_models_command_remakes_the_report_with_the_models(
    report_run: ReportRun, tmp_path: Path,
) -> None:
    out = linked_copy(report_run.out, tmp_path / "remade")
    assert not (out / "report.html").exists()
    assert main(["models", str(out)]) == 0  # already done: skipped, the report made again
    page = Page.read(out / "report.html")
    assert len(page.table("tracks-table")[1]) == 3
    assert sum(d["kind"] == "model" for d in page.viewer_data()) == 3


def test_a_rerun_removes_the_report_of_the_run_before(report_run: ReportRun,
                                                       tmp_path: Path) -> None:
    out = linked_copy(report_run.out, tmp_path / "rerun")
    rewrite(out / "report.html", "the report of an earlier run")
    # a rerun starts by removing it, with summary.json: a rerun that stops before its end
    # must not leave the page of the run before looking like its own
    from motionstereo.pipeline.products import ProductWriter

    ProductWriter(out)
    assert not (out / "report.html").exists() and not (out / "summary.json").exists()
