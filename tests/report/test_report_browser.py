"""The report in headless Chromium (the Debian package), offline: it loads with no script
error and fetches nothing, the viewer draws every data set, and the canvas on the screen is
not blank."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.report import write_report
from motionstereo.report.viewer import BACKGROUND_RGB
from tests.helpers.browser import browse, console_lines
from tests.helpers.report_page import Page
from tests.helpers.report_runs import HOSTILE_NAME, ReportRun, linked_copy, rewrite

pytestmark = pytest.mark.slow  # the session's run comes with the first test

def test_the_page_loads_offline_without_errors_and_draws_every_data_set(
    report_run: ReportRun, tmp_path: Path,
) -> None:
    path = report_run.out / "report.html"
    done = browse(path.as_uri() + "?selftest", tmp_path / "profile", "--dump-dom")
    assert console_lines(done.stderr) == []
    dom = Page.parse(done.stdout)
    errors = dom.by_id("js-errors")
    assert errors is not None
    assert errors.attrs["data-count"] == "0", errors.text  # the scripts ran, with no error
    assert errors.attrs["data-resources"] == "0", errors.attrs.get("data-resource-names")
    # the hostile folder name is text: its onerror did not run
    (title,) = [e.text for e in dom.elements if e.tag == "title"]
    assert title == f"motionstereo report \u2013 {report_run.out.resolve()}"
    assert title.endswith(HOSTILE_NAME)
    canvas = dom.by_id("viewer-canvas")
    assert canvas is not None
    width, height = int(canvas.attrs["width"]), int(canvas.attrs["height"])
    assert int(canvas.attrs["data-drawn-pixels"]) > 0.02 * width * height
    drawn = json.loads(canvas.attrs["data-selftest"])
    labels = [d["label"] for d in Page.read(path).viewer_data()]
    assert sorted(drawn) == sorted(labels) and len(labels) == 4  # three models, one cloud
    for label, pixels in drawn.items():
        assert pixels > 0.01 * width * height, (label, pixels)
    options = [e.text for e in dom.elements if e.tag == "option" and e.attrs.get("value", "")
               .isdigit()]
    assert options == labels  # the menu the script built


def test_the_viewer_on_the_screen_is_not_blank(report_run: ReportRun, tmp_path: Path) -> None:
    url = (report_run.out / "report.html").as_uri()
    dom = Page.parse(browse(url, tmp_path / "p1", "--dump-dom").stdout)
    left, top, width, height = (int(v) for v in
                                dom.by_id("viewer-canvas").attrs["data-page-rect"].split(","))
    assert width > 600 and height > 300 and top > 0
    shot = tmp_path / "shot.png"
    browse(url, tmp_path / "p2", f"--screenshot={shot}", window=(1280, top + height + 40))
    image = cv2.imread(str(shot))
    assert image is not None and image.shape[0] >= top + height
    canvas = image[top : top + height, left : left + width].astype(int)
    background = np.array(BACKGROUND_RGB[::-1])  # BGR
    differs = np.abs(canvas - background).max(axis=2) > 12
    # the canvas is where the page said (its border rows are background), and drawn on
    assert np.mean(differs[2:8, width // 4 : 3 * width // 4]) < 0.05
    assert differs.mean() > 0.03, differs.mean()
    centre = differs[height // 4 : 3 * height // 4, width // 4 : 3 * width // 4]
    assert centre.mean() > 0.05  # the model, not only the overlay's scale bar and axes
    assert canvas.std() > 8.0


def test_hostile_text_does_nothing_in_the_browser(report_run: ReportRun,
                                                   tmp_path: Path) -> None:
    out = linked_copy(report_run.out, tmp_path / "hostile")
    hostile = "</script><script>document.title='pwned'</script><img src=x onerror=alert(1)>"
    summary = json.loads((out / "summary.json").read_text())
    summary["warnings"] = [hostile]
    summary["inputs"]["clip"] = hostile
    rewrite(out / "summary.json", json.dumps(summary))
    done = browse(write_report(out).as_uri(), tmp_path / "profile", "--dump-dom")
    assert console_lines(done.stderr) == []
    dom = Page.parse(done.stdout)
    (title,) = [e.text for e in dom.elements if e.tag == "title"]
    assert title == f"motionstereo report \u2013 {out.resolve()}"
    assert dom.by_id("js-errors").attrs["data-count"] == "0"
    assert hostile in dom.by_id("attention").text  # shown as the text it is
