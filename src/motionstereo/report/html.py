"""The report page: one self-contained HTML file (styles, figures, point data and scripts
inline; nothing is fetched when it is viewed).

The page is a function of the run's products and its folder's path: no date, and none of
the durations the run recorded (``summary.json``'s timings, ``pairs.csv``'s ``match_s``), so
the same products always make the same page, byte for byte.

Every text that comes from a file (paths, names, settings, notes) goes through
:func:`html.escape`; the viewer's data is JSON with ``<``, ``>`` and ``&`` escaped
(:func:`~motionstereo.report.viewer.script_json`). Tables show the run's CSV cells verbatim,
so a number on the page is the number in the file.
"""

from __future__ import annotations

import base64
import html
import json
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from motionstereo.io.ply import read_ply
from motionstereo.io.product_list import PRODUCTS
from motionstereo.report import plots
from motionstereo.report.data import RunFiles, number, read_height, read_image
from motionstereo.report.viewer import (
    BACKGROUND_RGB,
    ERRORS_JS,
    VIEWER_JS,
    pack_points,
    script_json,
    subsample,
)

#: a table's empty cell (the CSV cell was empty: not measured)
EMPTY_CELL = "\u2013"
#: columns of the run's tables that hold durations: not shown, so that the same products
#: make the same page (a resumed run's timings differ from a clean run's)
TIMING_COLUMNS = frozenset({"match_s"})


@dataclass(frozen=True)
class ReportLimits:
    """How much of a run goes into the page (the rest stays in the files).

    Attributes:
        model_points: points of one object's model in the viewer, at most.
        all_model_points: points of all models together, at most (long runs: fewer each).
        min_model_points: a model keeps at least this many when the total is shared out.
        cloud_object_points: object points of the pair's cloud, at most.
        cloud_belt_points: belt points of the pair's cloud, at most.
        map_pairs: pairs whose colour/height/confidence maps are shown.
        size_plot_tracks: tracks in the size-distribution figure (those seen most).
        object_rows: rows of the per-pair object table.
        view_thumbnail_px: size of a track's rendered view in the table.
    """

    model_points: int = 20_000
    all_model_points: int = 150_000
    min_model_points: int = 1_000
    cloud_object_points: int = 30_000
    cloud_belt_points: int = 15_000
    map_pairs: int = 4
    size_plot_tracks: int = 40
    object_rows: int = 2_000
    view_thumbnail_px: int = 64


def page_start(*, title: str, heading: str, subtitle_html: str, made_from: str, nav_html: str,
               version: str) -> str:
    """The start of a report page, up to and with its error box (the caller escapes
    ``title``, ``subtitle_html`` and ``nav_html``; ``made_from`` is the code's own text)."""
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="motionstereo {e(version)}">
<title>{title}</title>
<script>{ERRORS_JS}</script>
<style>{_CSS}</style>
</head>
<body>
<header>
<h1>{e(heading)}</h1>
<p class="sub">{subtitle_html}</p>
<p class="sub">made by motionstereo {e(version)} from {made_from}; this page is
self-contained and works offline</p>
<nav>{nav_html}</nav>
</header>
<main>
<pre id="js-errors" class="box error" data-count="not run" data-resources="not measured"
 hidden></pre>
"""


def e(value: Any) -> str:
    """HTML-escaped text of any value."""
    return html.escape(str(value), quote=True)


def render_page(run: RunFiles, *, limits: ReportLimits, version: str) -> str:
    """The whole report of one run, as HTML text.

    Args:
        run: the run's files (:func:`~motionstereo.report.data.read_run`).
        limits: how much of the run goes into the page.
        version: the motionstereo version named on the page.
    """
    attention: list[tuple[str, str]] = []
    body = []
    summary_html = _summary_section(run)
    tracks_html = _objects_section(run, limits, attention)
    viewer_html = _viewer_section(run, limits, attention)
    motion_html = _motion_section(run, attention)
    pairs_html = _pairs_section(run)
    maps_html = _maps_section(run, limits)
    body.append(_attention_box(run, attention))
    body += [summary_html, tracks_html, viewer_html, motion_html, pairs_html, maps_html,
             _settings_section(run)]
    folder = str(run.out.resolve())
    nav = "".join(f'<a href="#{k}">{e(v)}</a>' for k, v in (
        ("summary", "Summary"), ("objects", "Objects"), ("viewer", "3D viewer"),
        ("motion", "Belt motion"), ("pairs", "Pairs"), ("maps", "Maps"),
        ("settings", "Settings")))
    kind = "binocular" if run.binocular else "motion stereo (one camera)"
    return page_start(
        title=f"motionstereo report &ndash; {e(folder)}", heading="motionstereo report",
        subtitle_html=f'{e(kind)} · <span class="path">{e(folder)}</span>',
        made_from="the run's files", nav_html=nav, version=version) + f"""{"".join(body)}
</main>
<footer>Every table shows the values of the run's files (<code>tracks.csv</code>,
<code>pairs.csv</code>, <code>objects.csv</code>) unchanged; figures are drawn from the same
files. {EMPTY_CELL} = empty in the file (not measured).</footer>
<script>{VIEWER_JS}</script>
</body>
</html>
"""


# ---------------------------------------------------------------- attention

def _attention_box(run: RunFiles, found: list[tuple[str, str]]) -> str:
    """The warnings, absences and notes, at the top of the page."""
    s = run.summary
    items: list[tuple[str, str]] = []
    if s.get("complete") is not True:
        items.append(("warning", "summary.json is not marked complete: the run did not "
                      "finish, and its products may be partial."))
    if s.get("models") == "pending":
        items.append(("warning", "the models stage was interrupted (summary.json: models "
                      "pending): rerun `motionstereo models OUT --force`."))
    items += [("warning", str(w)) for w in s.get("warnings") or []]
    if not run.pairs:
        items.append(("absent", "no stereo pair was made (pairs.csv is empty or missing): "
                      "there are no maps, clouds or measurements to show."))
    items += found
    items += [("note", str(n)) for n in s.get("notes") or []]
    labels = {"warning": "Warning", "absent": "Not in this report", "note": "Note"}
    if not any(level == "warning" for level, _ in items):
        items.insert(0, ("ok", "No warnings from the run."))
        labels["ok"] = "OK"
    rows = "".join(f'<li class="{level}"><b>{e(labels[level])}:</b> {_code(e(text))}</li>'
                   for level, text in items)
    n_warn = sum(level == "warning" for level, _ in items)
    n_absent = sum(level == "absent" for level, _ in items)
    cls = "warning" if n_warn else ("absent" if n_absent else "ok")
    return (f'<section id="attention" class="box {cls}" data-warnings="{n_warn}" '
            f'data-absent="{n_absent}"><h2>Read first</h2><ul>{rows}</ul></section>')


def _code(escaped: str) -> str:
    """```command``` in escaped text as ``<code>`` (the text is escaped already: it holds no
    tag a file could have put there)."""
    return re.sub(r"`([^`<>]+)`", r"<code>\1</code>", escaped)


# ---------------------------------------------------------------- summary

def _fmt(value: Any, digits: int = 1, unit: str = "") -> str:
    if isinstance(value, bool) or value is None:
        return EMPTY_CELL if value is None else str(value)
    if isinstance(value, int | float) and np.isfinite(value):
        text = f"{value:,.{digits}f}" if isinstance(value, float) else f"{value:,}"
        return text + (f" {unit}" if unit else "")
    return str(value)


def _summary_section(run: RunFiles) -> str:
    s = run.summary
    rows: list[tuple[str, str]] = []
    inputs = s.get("inputs") or {}
    if run.binocular:
        rows += [("left clip", str(s.get("left", ""))), ("right clip", str(s.get("right", ""))),
                 ("baseline", _fmt(s.get("baseline_mm"), 2, "mm")),
                 ("pairing", str(s.get("pairing", "")))]
    else:
        rows.append(("clip", str(s.get("clip", inputs.get("clip", "")))))
        for key in ("camera", "belt", "note"):
            if key in inputs:
                rows.append((key if key != "note" else "inputs", str(inputs[key])))
    if "frames" in s:
        rows.append(("frames", _fmt(s.get("frames"))))
    counts = s.get("status_counts") or {}
    status = ", ".join(f"{k}: {v}" for k, v in counts.items())
    rows.append(("stereo pairs", _fmt(s.get("pairs")) + (f" ({status})" if status else "")))
    if not run.binocular:
        rows.append(("target baseline", _fmt(s.get("target_baseline_mm"), 1, "mm")))
        rows.append(("dropped frames", _fmt(s.get("dropped_frames"))
                     + (" (time stamps rewritten by the recorder)"
                        if s.get("timestamps_rewritten") else "")))
        rows.append(("stopped frames", _fmt(s.get("stopped_frames"))))
        rows.append(("belt travel", _fmt(s.get("belt_travel_total_mm"), 1, "mm")))
        speeds = [number(r.get("speed_mm_s")) for r in run.frames or []]
        speeds = [v for v in speeds if v is not None]
        if speeds:
            rows.append(("belt speed (median)", _fmt(float(np.median(speeds)), 1, "mm/s")))
        rows.append(("scale on the belt", _fmt(s.get("px_per_mm"), 4, "px/mm")))
        rows.append(("camera above the belt", _fmt(s.get("belt_distance_mm"), 1, "mm")))
        fg = s.get("foreground") or {}
        if fg:
            modes = ", ".join(f"{k}: {v}" for k, v in (fg.get("pairs_by_mode") or {}).items())
            rows.append(("foreground", f"{fg.get('mode', '')} ({modes}): {fg.get('reason', '')}"))
        rows.append(("segmentation", str(s.get("segmentation", ""))))
    if isinstance(s.get("products"), list):  # --products: what the maps below can show

        left_out = [p for p in PRODUCTS if p not in s["products"]]
        rows.append(("products written", ", ".join(s["products"]) + (
            f" (not written, by --products: {', '.join(left_out)})" if left_out else "")))
    rows.append(("objects measured in the pairs", _fmt(s.get("objects_found"))))
    if run.tracks is not None:
        with_model = sum(1 for r in run.tracks if (number(r.get("model_points")) or 0) > 0)
        rows.append(("tracked objects", f"{len(run.tracks)} ({with_model} with a fused model)"))
    else:
        rows.append(("tracked objects", f"{EMPTY_CELL} (no tracks.csv)"))
    table = "".join(f"<tr><th>{e(k)}</th><td>{e(v)}</td></tr>" for k, v in rows)
    return (f'<section id="summary"><h2>Summary</h2><table class="kv">{table}</table>'
            f"{_evaluation(run)}</section>")


def _evaluation(run: RunFiles) -> str:
    ev = run.evaluation
    if not ev:
        return ""
    rows = []
    for key, label in (("height_error_objects", "height error on objects"),
                       ("height_error_belt", "height error on the belt")):
        m = ev.get(key) or {}
        if m:
            rows.append((label, f"median {_fmt(m.get('median_mm'), 2)} mm, IQR "
                         f"{_fmt(m.get('iqr_mm'), 2)} mm, |e| p95 {_fmt(m.get('p95_abs_mm'), 2)}"
                         f" mm, RMS {_fmt(m.get('rms_mm'), 2)} mm (n = {_fmt(m.get('n'))})"))
    for key, label in (("object_coverage", "object pixels with a height"),
                       ("object_lost_visible", "object pixels lost (seen in both frames)")):
        if isinstance(ev.get(key), int | float):
            rows.append((label, f"{100 * ev[key]:.1f} %"))
    for tid, o in (ev.get("objects") or {}).items():
        if isinstance(o, dict) and "cloud_to_cad_median_mm" in o:
            rows.append((f"object {tid} ({o.get('kind', '')})",
                         f"cloud to CAD: median {_fmt(o.get('cloud_to_cad_median_mm'), 2)} mm, "
                         f"IQR {_fmt(o.get('cloud_to_cad_iqr_mm'), 2)} mm"))
    path = run.out / "evaluation.json"
    stale = ""
    summary_path = run.out / "summary.json"
    if path.stat().st_mtime < summary_path.stat().st_mtime - 1.0:
        stale = (' <span class="warn-text">(evaluation.json is older than this run\'s '
                 "summary: it may be of an earlier run)</span>")
    truth = (ev.get("truth") or {}).get("path", "")
    table = "".join(f"<tr><th>{e(k)}</th><td>{e(v)}</td></tr>" for k, v in rows)
    return (f'<h3>Accuracy against the ground truth</h3><p class="caption">From '
            f"<code>evaluation.json</code> (truth: <span class=\"path\">{e(truth)}</span>)"
            f"{stale}</p><table class=\"kv\">{table}</table>")


# ---------------------------------------------------------------- objects

def _pretty(column: str) -> str:
    unit = ""
    for suffix, u in (("_mm3", "mm³"), ("_mm2", "mm²"), ("_mm", "mm"), ("_s", "s"),
                      ("_px", "px")):
        if column.endswith(suffix):
            column, unit = column[: -len(suffix)], u
            break
    text = column.replace("_iqr", " IQR").replace("_", " ")
    return f"{text} ({unit})" if unit else text


def table_html(rows: list[dict[str, str]], *, table_id: str, columns: Iterable[str] | None = None,
               lead: list[str] | None = None, limit: int | None = None) -> str:
    """A table of CSV rows, cells verbatim (empty: :data:`EMPTY_CELL`).

    Args:
        rows: the CSV rows.
        table_id: the table element's id.
        columns: columns in order (default: the first row's).
        lead: extra HTML for a first cell per row (not from the file; no ``data-column``).
        limit: at most this many rows.
    """
    cols = list(columns if columns is not None else (rows[0] if rows else []))
    head = ("<th></th>" if lead is not None else "") + "".join(
        f'<th data-column="{e(c)}" title="{e(c)}">{e(_pretty(c))}</th>' for c in cols)
    body = []
    for i, row in enumerate(rows[:limit] if limit is not None else rows):
        cells = [] if lead is None else [f'<td class="thumb">{lead[i]}</td>']
        for c in cols:
            value = row.get(c, "")
            cls = ' class="num"' if number(value) is not None else ""
            text = (e(value) if value != ""
                    else f'<span title="empty in the file">{EMPTY_CELL}</span>')
            cells.append(f'<td data-column="{e(c)}"{cls}>{text}</td>')
        body.append(f"<tr>{''.join(cells)}</tr>")
    return (f'<div class="scroll"><table id="{e(table_id)}" class="data"><thead><tr>{head}'
            f"</tr></thead><tbody>{''.join(body)}</tbody></table></div>")


def _view_thumbnail(run: RunFiles, track_id: int, size_px: int) -> str:
    views = run.track_views(track_id)
    if not views:
        return ""
    pick = next((v for v in views if v.stem.startswith("az045_el45")), views[0])
    image = read_image(pick)
    if image is None:
        return ""
    scale = size_px / max(image.shape[:2])
    small = cv2.resize(image, (max(1, round(image.shape[1] * scale)),
                               max(1, round(image.shape[0] * scale))),
                       interpolation=cv2.INTER_AREA)
    ok, png = cv2.imencode(".png", small)
    if not ok:
        return ""

    uri = "data:image/png;base64," + base64.b64encode(png.tobytes()).decode("ascii")
    return (f'<img src="{uri}" width="{small.shape[1]}" height="{small.shape[0]}" '
            f'alt="model of object {track_id}, {e(pick.stem)}" title="{e(pick.name)}">')


def _objects_section(run: RunFiles, limits: ReportLimits,
                     attention: list[tuple[str, str]]) -> str:
    parts = ['<section id="objects"><h2>Objects</h2>']
    if run.tracks is None:
        if run.binocular:
            text = ("no tracks or fused models: the models stage needs a monocular run (the "
                    "belt's travel in frames.csv); the per-pair measurements are below.")
        else:
            text = ("no tracks.csv and no fused models: the models stage has not run on this "
                    "folder (`motionstereo run --no-models`, or it was interrupted). Run "
                    "`motionstereo models OUT` and this report is made again with them.")
        attention.append(("absent", text))
        parts.append(f'<p class="box absent" id="no-tracks">{_code(e(text))}</p>')
    else:
        if not run.models_complete:
            attention.append(("warning", "tracks.csv is present but models/manifest.json is "
                              "not: the models stage did not finish, and tracks.csv may be of "
                              "an earlier run. Rerun `motionstereo models OUT --force`."))
        no_model = [r.get("track_id", "") for r in run.tracks
                    if (number(r.get("model_points")) or 0) <= 0]
        if no_model:
            attention.append(("note", f"{len(no_model)} of {len(run.tracks)} tracked "
                              f"object(s) have too few confirmed points for a fused model "
                              f"(track(s) {', '.join(no_model[:20])}"
                              f"{'…' if len(no_model) > 20 else ''}); their model columns "
                              "are empty."))
        lead = []
        for r in run.tracks:
            tid = number(r.get("track_id"))
            lead.append("" if tid is None else _view_thumbnail(run, int(tid),
                                                               limits.view_thumbnail_px))
        parts.append(f"<h3>Tracked objects ({len(run.tracks)})</h3>")
        parts.append('<p class="caption">One row per object followed along the belt '
                     "(<code>tracks.csv</code>): length, width, height and volume are medians "
                     "over the pairs that see the whole object, with their IQR; "
                     "<i>model</i> columns measure the object fused over all its pairs; "
                     "<i>merged pairs</i>: the pairs whose heights hold two or more separate "
                     "tops (objects touching read as one, or broken heights).</p>")
        parts.append(table_html(run.tracks, table_id="tracks-table", lead=lead))
        lf = plots.length_frequency_plot(run.tracks)
        if lf is not None:
            parts.append(_figure(lf, "Length\u2013frequency of the tracked objects",
                                 "Each object's median length over the pairs that see it "
                                 "whole (its model's length when no pair sees it whole).",
                                 "length-frequency"))
    if run.objects:
        if run.binocular:
            parts.append('<p class="caption">A binocular run numbers the objects of each pair '
                         "on their own (no object is followed from pair to pair): their sizes "
                         "are in the per-pair table.</p>")
        else:
            parts.append(_sizes_figure(run, limits))
        cut = (f", first {limits.object_rows} shown"
               if len(run.objects) > limits.object_rows else "")
        parts.append(f"<details><summary>Per-pair measurements (objects.csv, "
                     f"{len(run.objects)} rows{cut})</summary>")
        parts.append(table_html(run.objects, table_id="objects-table",
                                limit=limits.object_rows))
        parts.append("</details>")
    elif run.objects is None:
        attention.append(("absent", "objects.csv is missing: no per-pair measurements."))
    else:
        parts.append('<p class="box absent">No object was measured in any pair.</p>')
    parts.append("</section>")
    return "".join(parts)


def _sizes_figure(run: RunFiles, limits: ReportLimits) -> str:
    """The per-pair sizes of each track (the most seen ones), with its median and model."""
    sizes = plots.track_sizes_plot(run.objects or [], run.tracks,
                                   max_tracks=limits.size_plot_tracks)
    if sizes is None:
        return ""
    picture, shown = sizes
    n_tracks = len({r.get("track_id") for r in run.objects or []})
    extra = (f" The {len(shown)} objects seen in the most pairs, of {n_tracks}."
             if len(shown) < n_tracks else "")
    return _figure(picture, "Size per object, pair by pair",
                   "Each dot is one pair's measurement (objects.csv): filled when the object "
                   "is whole in view, hollow when the view cuts it. Bars: the track's median "
                   "over whole views; diamonds: the fused model." + extra, "track-sizes")


def _figure(picture: plots.Picture, title: str, caption: str, fig_id: str) -> str:
    return (f'<figure id="fig-{e(fig_id)}"><img src="{picture.uri}" '
            f'width="{picture.width_px}" height="{picture.height_px}" alt="{e(title)}">'
            f"<figcaption><b>{e(title)}.</b> {e(caption)}</figcaption></figure>")


# ---------------------------------------------------------------- viewer

def _viewer_section(run: RunFiles, limits: ReportLimits,
                    attention: list[tuple[str, str]]) -> str:
    datasets = []
    models = []
    for r in run.tracks or []:
        tid = number(r.get("track_id"))
        path = run.model_path(int(tid)) if tid is not None else None
        if path is not None:
            models.append((int(tid), path))
    if models:
        share = max(limits.min_model_points, limits.all_model_points // len(models))
        per_model = min(limits.model_points, share)
        for tid, path in models:
            cloud = read_ply(path)
            keep = subsample(len(cloud["xyz_mm"]), per_model, seed=tid)
            datasets.append(pack_points(
                cloud["xyz_mm"][keep], cloud["colour_rgb"][keep],
                label=f"object {tid}: fused model", kind="model",
                frame="object frame (origin on the belt below the footprint centre), mm",
                total_points=len(cloud["xyz_mm"])))
    pair = _cloud_pair(run)
    cloud_note = ""
    if pair is not None:
        packed, cloud_note = _pair_cloud(run, pair, limits, read_ply)
        if packed is not None:
            datasets.append(packed)
    elif run.pairs:
        attention.append(("absent", "no point clouds (the run was made with --no-clouds)"
                          + (": the 3D viewer shows the fused models only." if models
                             else ".")))
    parts = ['<section id="viewer-section"><h2 id="viewer-title">3D viewer</h2>']
    if not datasets:
        text = "nothing to show in 3D: no fused model and no point cloud in this run."
        attention.append(("absent", text))
        parts.append(f'<p class="box absent" id="viewer">{e(text)}</p></section>')
        return "".join(parts)
    shown = [f"{len(models)} fused model(s)" if models else "",
             "one pair's point cloud" if len(datasets) > len(models) else ""]
    parts.append(f'<p class="caption">{e(" and ".join(x for x in shown if x))}, points '
                 "coloured by their colour or by their height. Drag to rotate, wheel to zoom, "
                 f"double-click to reset. {e(cloud_note)}</p>")
    bg = "rgb({}, {}, {})".format(*BACKGROUND_RGB)
    parts.append(f"""<div id="viewer" class="viewer">
<div class="controls">
<label>show <select class="viewer-data"></select></label>
<label>colour by <select class="viewer-colour"><option value="colour">colour</option>
<option value="height">height (z)</option></select></label>
<label>point size <input class="viewer-size" type="range" min="1" max="5" value="2"></label>
<button type="button" class="viewer-reset">reset view</button>
</div>
<div class="canvas-holder"><canvas id="viewer-canvas" width="900" height="504"
 style="background:{bg}" data-drawn-pixels="0"></canvas></div>
<p class="viewer-info"></p>
</div>
<script type="application/json" id="viewer-data">{script_json(datasets)}</script>
</section>""")
    return "".join(parts)


def _cloud_pair(run: RunFiles) -> str | None:
    """The pair whose cloud the viewer shows: most objects whole in view, then most objects,
    then the middle of the run; only pairs with a cloud file."""
    names = [n for n in run.pair_names() if (run.out / "clouds" / f"{n}.ply").is_file()]
    if not names:
        return None
    whole: dict[str, int] = {}
    count: dict[str, int] = {}
    for r in run.objects or []:
        p = number(r.get("pair"))
        if p is None:
            continue
        key = f"{int(p):06d}"
        count[key] = count.get(key, 0) + 1
        whole[key] = whole.get(key, 0) + (r.get("whole_in_view", "").lower() == "true")
    mid = len(names) / 2
    return max(names, key=lambda n: (whole.get(n, 0), count.get(n, 0),
                                     -abs(names.index(n) - mid)))


def _pair_cloud(run: RunFiles, name: str, limits: ReportLimits,
                read_ply: Any) -> tuple[dict[str, Any] | None, str]:
    """The pair's cloud packed for the viewer, objects emphasised (and a note on how)."""
    cloud = read_ply(run.out / "clouds" / f"{name}.ply")
    xyz, rgb = cloud["xyz_mm"], cloud["colour_rgb"]
    height = read_height(run.out, name)
    labels = read_image(run.out / "foreground" / f"{name}.png")
    note = ""
    if (height is not None and labels is not None and labels.shape[:2] == height.shape
            and int(np.isfinite(height).sum()) == len(xyz)):
        # the cloud holds the valid pixels of the height map, in row-major order
        emph = labels[np.isfinite(height)].reshape(-1) > 0
    else:
        emph = xyz[:, 2] > 5.0
        note = ("(Objects in the cloud are its points more than 5 mm above the belt: its "
                "points are not one per valid pixel of the pair's maps, e.g. --clouds "
                "objects.)")
    obj = np.flatnonzero(emph)
    belt = np.flatnonzero(~emph)
    keep = np.sort(np.concatenate([
        obj[subsample(len(obj), limits.cloud_object_points, seed=1)],
        belt[subsample(len(belt), limits.cloud_belt_points, seed=2)]]))
    return pack_points(xyz[keep], rgb[keep], emphasis=emph[keep], kind="cloud",
                       label=f"pair {name}: point cloud (objects bright, belt dimmed)",
                       frame="belt frame (x along travel, z up), mm",
                       total_points=len(xyz)), note


# ---------------------------------------------------------------- motion and pairs

def _motion_section(run: RunFiles, attention: list[tuple[str, str]]) -> str:
    parts = ['<section id="motion"><h2>Belt motion</h2>']
    if run.frames is None:
        text = ("no belt motion: a binocular run does not measure it (no frames.csv)."
                if run.binocular else "frames.csv is missing: no belt-motion plot.")
        attention.append(("absent" if not run.binocular else "note", text))
        parts.append(f'<p class="box absent">{e(text)}</p></section>')
        return "".join(parts)
    plot = plots.belt_motion_plot(run.frames)
    if plot is None:
        parts.append('<p class="box absent">frames.csv has no frames.</p></section>')
        return "".join(parts)
    uri, counts = plot
    if counts["dropped"]:
        attention.append(("note", f"the recorder dropped {counts['dropped']} frame(s) (in "
                          f"{counts['frames_with_drops']} gap(s)); they are marked red in the "
                          "belt-motion plot."))
    parts.append(f'<div id="motion-counts" data-dropped="{counts["dropped"]}" '
                 f'data-frames-with-drops="{counts["frames_with_drops"]}" '
                 f'data-predicted="{counts["predicted"]}" hidden></div>')
    parts.append(_figure(uri, "Belt speed and travel uncertainty over time",
                         f"From frames.csv ({len(run.frames)} frames). Top: the belt speed of "
                         "the smoothed track; red lines and triangles: frames the recorder "
                         f"dropped ({counts['dropped']} in all); grey crosses: travel not "
                         f"measured ({counts['predicted']}); orange: travel measured on the "
                         f"objects ({counts['objects']}). Bottom: \u03c3 of each frame's measured "
                         "travel.", "motion"))
    parts.append("</section>")
    return "".join(parts)


def _pairs_section(run: RunFiles) -> str:
    parts = ['<section id="pairs"><h2>Pairs</h2>']
    if not run.pairs:
        parts.append('<p class="box absent">No pair.</p></section>')
        return "".join(parts)
    uri = plots.pairs_plot(run.pairs)
    if uri is not None:
        parts.append(_figure(uri, "Per pair: valid pixels, baseline and objects",
                             "From pairs.csv: the share of the grid with a valid height, the "
                             "belt travel between the pair's frames, and the objects measured; "
                             "red stars: the segmenter and the heights disagreed (see the "
                             "segmentation_check column).", "pairs"))
    columns = [c for c in run.pairs[0] if c not in TIMING_COLUMNS]
    parts.append(f"<details><summary>pairs.csv ({len(run.pairs)} rows; its timing columns "
                 "are left out)</summary>")
    parts.append(table_html(run.pairs, table_id="pairs-table", columns=columns))
    parts.append("</details></section>")
    return "".join(parts)


def _maps_section(run: RunFiles, limits: ReportLimits) -> str:
    parts = ['<section id="maps"><h2>Maps</h2>']
    names = run.pair_names()
    if not names:
        parts.append('<p class="box absent">No pair.</p></section>')
        return "".join(parts)
    first = _cloud_pair(run)
    picks = [first] if first is not None else []
    n = limits.map_pairs
    for idx in np.linspace(0, len(names) - 1, num=min(n, len(names))).round().astype(int):
        if len(picks) >= n:
            break
        if names[idx] not in picks:
            picks.append(names[idx])
    rows = {f"{int(number(r.get('pair')) or 0):06d}": r for r in run.pairs or []}
    max_height = number(str((run.summary.get("config") or {}).get("max_height_mm", "")))
    maps = []
    for name in sorted(picks):
        colour = read_image(run.out / "colour" / f"{name}.png", flags=cv2.IMREAD_COLOR)
        height = read_height(run.out, name)
        confidence = read_image(run.out / "confidence" / f"{name}.png")
        if colour is not None or height is not None or confidence is not None:
            maps.append((name, colour, height, confidence))
    # one height scale for every pair shown: the same colour is the same height
    tops = []
    for _, _, h, _ in maps:
        raised = h[np.isfinite(h) & (h > 3.0)] if h is not None else np.array([])
        if raised.size:  # the objects' heights, not the belt's
            tops.append(float(np.percentile(raised, 99.8)))
    top = max(tops) if tops else None
    if top is not None and max_height is not None:
        top = min(top, max_height)
    top = max(top or 0.0, 5.0)
    if maps:
        parts.append(_scales(top))
    shown = 0
    for name, colour, height, confidence in maps:
        pictures = plots.map_pictures(colour, height, confidence, max_height_mm=top)
        r = rows.get(name, {})
        cells = []
        for key, title in (("colour", "colour (left aligned frame)"),
                           ("height", "height above the belt"),
                           ("confidence", "match confidence")):
            picture = pictures.get(key)
            body = (f'<img src="{picture.uri}" width="{picture.width_px}" '
                    f'height="{picture.height_px}" alt="{e(title)}, pair {e(name)}">'
                    if picture is not None else f'<p class="caption">no {e(key)} map</p>')
            cells.append(f"<div><div class=\"maptitle\">{e(title)}</div>{body}</div>")
        caption = (f"frames {r.get('left_frame', '?')} (left) and {r.get('right_frame', '?')} "
                   f"(right), baseline {r.get('baseline_mm', '?')} mm, {r.get('objects', '?')} "
                   f"object(s), valid fraction {r.get('valid_fraction', '?')}.")
        parts.append(f'<figure id="fig-maps-{e(name)}"><div class="maps">{"".join(cells)}'
                     f"</div><figcaption><b>Pair {e(name)}.</b> {e(caption)}</figcaption>"
                     "</figure>")
        shown += 1
    if not shown:
        parts.append('<p class="box absent">No map files (colour/height_mm/confidence).</p>')
    elif len(names) > shown:
        parts.append(f'<p class="caption">{shown} of {len(names)} pairs shown; every pair\'s '
                     "maps are in colour/, height_mm/ and confidence/.</p>")
    parts.append("</section>")
    return "".join(parts)


def _scales(top_mm: float) -> str:
    """The colour scales of the height and confidence maps (HTML, with ticks)."""
    def scale(css: str, ticks: list[str], label: str) -> str:
        marks = "".join(f"<span>{e(t)}</span>" for t in ticks)
        return (f'<div class="scale"><div class="bar" style="background: {css}"></div>'
                f'<div class="ticks">{marks}</div><div class="scalelabel">{e(label)}</div>'
                "</div>")

    steps = [f"{top_mm * k / 4:.0f}" for k in range(5)]
    return ('<div class="scales">'
            + scale(plots.scale_css("viridis"), steps, "height above the belt (mm); grey: "
                    "no valid height")
            + scale(plots.scale_css("magma"), ["0", "0.25", "0.5", "0.75", "1"],
                    "match confidence")
            + "</div>")


def _settings_section(run: RunFiles) -> str:
    s = run.summary
    config = s.get("config")
    parts = ['<section id="settings"><h2>Settings</h2>']
    for title, value in (("configuration (summary.json: config)", config),
                         ("inputs", s.get("inputs"))):
        if value:
            parts.append(f"<details><summary>{e(title)}</summary><pre>"
                         f"{e(json.dumps(value, indent=1, default=str))}</pre></details>")
    listing = []
    for sub in ("pairs.csv", "frames.csv", "objects.csv", "tracks.csv", "summary.json",
                "clouds", "models", "views", "height_mm", "colour", "confidence"):
        path = run.out / sub
        if path.is_dir():
            listing.append(f"{sub}/ ({sum(1 for _ in path.iterdir())} files)")
        elif path.is_file():
            listing.append(sub)
        else:
            listing.append(f"{sub}: absent")
    parts.append(f"<p class=\"caption\">Files read: {e('; '.join(listing))}.</p></section>")
    return "".join(parts)


def report_size_note(path: Path) -> str:
    """The report's size in words."""
    return f"{path.stat().st_size / 1e6:.1f} MB"


_CSS = """
:root { --fg: #1d2430; --muted: #5b6473; --line: #d9dee6; --accent: #1f5fa8; }
* { box-sizing: border-box; }
body { margin: 0; font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif;
  color: var(--fg); background: #f4f6f9; }
header { background: #17324d; color: #fff; padding: 18px 28px 10px; }
header h1 { margin: 0 0 4px; font-size: 24px; }
header .sub { margin: 2px 0; color: #c9d6e4; font-size: 13px; }
header .path { font-family: ui-monospace, Menlo, Consolas, monospace; }
nav { margin-top: 10px; }
nav a { color: #fff; margin-right: 16px; text-decoration: none; font-size: 14px;
  border-bottom: 1px solid transparent; }
nav a:hover { border-bottom-color: #fff; }
main { max-width: 1240px; margin: 0 auto; padding: 16px 24px 40px; }
section { background: #fff; border: 1px solid var(--line); border-radius: 8px;
  padding: 14px 20px 18px; margin: 16px 0; }
h2 { margin: 4px 0 10px; font-size: 20px; color: #17324d; }
h3 { margin: 16px 0 6px; font-size: 16px; }
.box { border-radius: 8px; padding: 10px 16px; border: 1px solid; }
section.box { padding: 10px 20px; }
.box ul { margin: 4px 0; padding-left: 20px; }
.box li { margin: 3px 0; }
.warning { background: #fff5e0; border-color: #e0a030; }
.absent { background: #eef1f6; border-color: #9aa7b8; }
.ok { background: #eaf7ec; border-color: #63b174; }
.error { background: #fdecec; border-color: #d64545; white-space: pre-wrap; }
li.warning, li.absent, li.ok, li.note { background: none; }
li.warning b { color: #a35f00; } li.absent b { color: #4b5a70; } li.ok b { color: #26733a; }
li.note b { color: #1f5fa8; }
.warn-text { color: #a35f00; }
table.kv { border-collapse: collapse; width: 100%; }
table.kv th { text-align: left; vertical-align: top; width: 240px; color: var(--muted);
  font-weight: 500; padding: 3px 12px 3px 0; }
table.kv td { padding: 3px 0; word-break: break-word; }
.scroll { overflow-x: auto; }
table.data { border-collapse: collapse; font-size: 12px; margin: 6px 0;
  font-variant-numeric: tabular-nums; }
table.data th { background: #eef2f7; padding: 5px 6px; border-bottom: 2px solid var(--line);
  text-align: right; vertical-align: bottom; font-weight: 600; min-width: 44px; }
table.data td { padding: 3px 6px; border-bottom: 1px solid #edf0f4; text-align: left;
  white-space: nowrap; }
table.data td.num { text-align: right; }
table.data tbody tr:hover { background: #f6f9fc; }
td.thumb img { display: block; background: repeating-conic-gradient(#eee 0 25%, #fff 0 50%)
  0 0 / 12px 12px; border-radius: 4px; }
figure { margin: 14px 0; }
figure img { max-width: 100%; height: auto; border: 1px solid var(--line); border-radius: 4px; }
figcaption, .caption { color: var(--muted); font-size: 13px; margin: 4px 0; }
.maps { display: grid; grid-template-columns: repeat(3, 1fr); gap: 8px; }
.maps img { width: 100%; height: auto; border-radius: 2px; }
.maptitle { font-size: 12px; color: var(--muted); margin-bottom: 2px; }
.scales { display: flex; gap: 40px; flex-wrap: wrap; margin: 6px 0 10px; }
.scale { width: 320px; font-size: 12px; color: var(--muted); }
.scale .bar { height: 12px; border-radius: 2px; border: 1px solid var(--line); }
.scale .ticks { display: flex; justify-content: space-between; }
details { margin: 8px 0; }
summary { cursor: pointer; color: var(--accent); }
pre { background: #f6f8fa; padding: 8px; border-radius: 6px; overflow-x: auto; font-size: 12px; }
code { background: #eef1f5; padding: 0 3px; border-radius: 3px; font-size: 90%; }
.viewer .controls { display: flex; flex-wrap: wrap; gap: 18px; align-items: center;
  margin-bottom: 8px; font-size: 14px; }
.viewer select, .viewer button { font: inherit; padding: 2px 6px; }
.canvas-holder { width: 100%; }
.canvas-holder canvas { display: block; width: 100%; height: auto; border-radius: 6px;
  cursor: grab; touch-action: none; }
.viewer-info { color: var(--muted); font-size: 13px; }
footer { max-width: 1240px; margin: 0 auto 30px; padding: 0 24px; color: var(--muted);
  font-size: 12px; }
"""
