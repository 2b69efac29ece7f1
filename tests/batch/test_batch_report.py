"""``ROOT/report.html``: written at the end of a batch and by ``motionstereo report ROOT``; its
numbers are those of ``batch.csv`` and the pooled ``tracks.csv``; it says what failed or did
not finish; text from the files is escaped; it loads in headless Chromium without errors."""

from __future__ import annotations

import csv
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from motionstereo.batch import run_batch
from motionstereo.report.batch import (
    group_sizes,
    is_batch_root,
    track_length_mm,
    write_batch_report,
)
from tests.helpers.browser import browse, console_lines
from tests.helpers.report_page import Page

pytestmark = pytest.mark.slow  # one batch of three clips, for the module

SETTINGS = {"max_pairs": 3, "clouds": "none"}
HOSTILE = "<img src=x onerror=\"document.title='pwned'\"> & Co"


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def batch_root(clips: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Clips a and b of two vessels (one named with HTML), a broken clip, per-clip reports."""
    tmp = tmp_path_factory.mktemp("batch-report")
    broken = tmp / "broken"
    broken.mkdir()
    (broken / "clip.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42" + os.urandom(2000))
    for name in ("camera.yaml", "belt.yaml"):
        shutil.copyfile(clips["b"] / name, broken / name)
    manifest = tmp / "manifest.csv"
    with open(manifest, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["clip", "camera", "belt", "id", "vessel", "trip"])
        for clip_id, folder, vessel, trip in (("a", clips["a"], HOSTILE, "7"),
                                              ("b", clips["b"], "Northern Star", "7"),
                                              ("broken", broken, "Northern Star", "8")):
            w.writerow([folder / "clip.mp4", folder / "camera.yaml", folder / "belt.yaml",
                        clip_id, vessel, trip])
    root = tmp / "root"
    result = run_batch(manifest, root, workers=2, settings=SETTINGS, report=True)
    assert result.counts == {"done": 2, "failed": 1}, [s.reason for s in result.statuses]
    assert result.report == root / "report.html"
    return root


def _summary_values(page: Page) -> dict[str, str]:
    return {el.attrs["data-key"]: el.attrs["data-value"] for el in page.elements
            if el.tag == "td" and "data-key" in el.attrs}


def test_the_batch_report_holds_the_numbers_of_batch_csv_and_the_pooled_tracks(
        batch_root: Path) -> None:
    page = Page.read(batch_root / "report.html")
    status = _rows(batch_root / "batch.csv")
    tracks = _rows(batch_root / "tracks.csv")
    done = [r for r in status if r["status"] == "done"]
    values = _summary_values(page)
    assert values["clips"] == "3" and values["done"] == "2" and values["failed"] == "1"
    for key in ("pairs", "objects", "tracks"):
        assert values[key] == str(sum(int(r[key]) for r in done)), key
    assert int(values["pairs"]) == 6 and int(values["tracks"]) == len(tracks) > 0
    assert values["duration_s"] == f"{sum(float(r['duration_s']) for r in done):.2f}"
    peaks = [float(r["peak_rss_mb"]) for r in status if r["peak_rss_mb"]]
    assert values["peak_rss_mb"] == f"{max(peaks):.1f}"
    assert values["pooled_tracks"] == str(len(tracks))
    assert values["pooled_objects"] == str(len(_rows(batch_root / "objects.csv")))
    # every clip's row, cell for cell, and a link to its own report where it has one
    header, rows = page.table("batch-clips")
    assert header == list(status[0])
    assert rows == [{k: (v or "\u2013") for k, v in r.items()} for r in status]
    links = [el.attrs["href"] for el in page.elements if el.tag == "a"
             and el.attrs.get("href", "").endswith("report.html")]
    assert links == ["a/report.html", "b/report.html"]
    assert all((batch_root / link).is_file() for link in links)
    # the failed clip and its reason come first
    attention = page.by_id("attention")
    assert attention is not None and attention.attrs["data-warnings"] == "1"
    failed = next(r for r in status if r["clip_id"] == "broken")
    assert f"clip broken failed: {failed['reason']}" in " ".join(attention.text.split())
    # sizes per clip and per metadata group, recomputed here from tracks.csv
    for by in ("clip_id", "vessel", "trip"):
        _, got = page.table(f"sizes-{by}")
        groups: dict[str, list[dict[str, str]]] = {}
        for r in tracks:
            groups.setdefault(r[by], []).append(r)
        assert [g["group"] for g in got] == list(groups)
        for g in got:
            members = groups[g["group"]]
            lengths = [v for r in members if (v := track_length_mm(r)) is not None]
            assert g["tracks"] == str(len(members))
            assert g["with_length"] == str(len(lengths))
            assert g["length_median_mm"] == f"{np.median(lengths):.1f}"
            q1, q3 = np.percentile(lengths, [25, 75])
            assert g["length_iqr_mm"] == f"{q3 - q1:.1f}"
            heights = [float(r["max_height_mm"]) for r in members if r["max_height_mm"]]
            assert g["max_height_median_mm"] == (f"{np.median(heights):.1f}" if heights
                                                 else "\u2013")
    assert {g.key for g in group_sizes(tracks, "vessel")} == {HOSTILE, "Northern Star"}
    assert page.by_id("fig-lengths-vessel") is not None


def test_text_from_the_files_is_escaped(batch_root: Path) -> None:
    text = (batch_root / "report.html").read_text()
    assert HOSTILE not in text and "&lt;img src=x onerror=" in text
    page = Page.read(batch_root / "report.html")
    assert not [el for el in page.elements if el.tag == "img" and "onerror" in el.attrs]


def test_motionstereo_report_on_a_batch_root_makes_the_same_page(batch_root: Path,
                                                                 tmp_path: Path) -> None:
    from motionstereo.cli import main

    assert is_batch_root(batch_root) and not is_batch_root(batch_root / "a")
    target = tmp_path / "again.html"
    assert main(["report", str(batch_root), "--output", str(target)]) == 0
    assert target.read_bytes() == (batch_root / "report.html").read_bytes()


def test_an_unfinished_batch_does_not_look_finished(batch_root: Path, tmp_path: Path) -> None:
    root = tmp_path / "root"
    root.mkdir()
    for name in ("batch.csv", "tracks.csv", "objects.csv"):
        shutil.copyfile(batch_root / name, root / name)
    rows = _rows(root / "batch.csv")
    rows[1]["status"] = "running"
    with open(root / "batch.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    page = Page.read(write_batch_report(root))
    attention = page.by_id("attention")
    assert attention is not None and attention.attrs["data-warnings"] == "2"
    said = " ".join(attention.text.split())
    assert "1 clip(s) did not finish (queued or running: b)" in said
    assert "Every clip of the batch finished" not in said
    assert _summary_values(page)["done"] == "1"


def test_a_folder_without_batch_csv_is_refused_by_name(tmp_path: Path) -> None:
    from motionstereo.errors import InputError

    with pytest.raises(InputError, match=r"no batch\.csv: not a batch root"):
        write_batch_report(tmp_path)


def test_the_batch_report_loads_in_chromium_without_errors(batch_root: Path,
                                                           tmp_path: Path) -> None:
    done = browse((batch_root / "report.html").as_uri(), tmp_path / "profile", "--dump-dom")
    assert console_lines(done.stderr) == []
    dom = Page.parse(done.stdout)
    errors = dom.by_id("js-errors")
    assert errors is not None
    assert errors.attrs["data-count"] == "0", errors.text  # its script ran, with no error
    assert errors.attrs["data-resources"] == "0", errors.attrs.get("data-resource-names")
    (title,) = [el.text for el in dom.elements if el.tag == "title"]
    assert title == f"motionstereo batch report \u2013 {batch_root.resolve()}"
    figures = [el for el in dom.elements if el.tag == "img"]
    assert len(figures) >= 4  # all clips, by clip, vessel and trip
