"""``ROOT/report.html``: a batch's report, one self-contained page.

Made from the batch root's files only (``batch.csv``, the pooled ``tracks.csv`` and
``objects.csv``), so ``motionstereo report ROOT`` makes the same page later. It says first
what did not finish (failed clips with their reasons, clips still queued or running), then
the batch in numbers (clips, pairs, objects, tracks, the clips' run time, the largest peak
memory), every clip's ``batch.csv`` row with a link to its own ``report.html``, and the
pooled tracks' sizes per clip and per metadata group (vessel, trip, haul...): a table of each
group's count, medians and spreads and a box plot of its lengths.

A track's length is its median over the pairs that see it whole (``length_mm``), else its
fused model's (``model_length_mm``), as in the run report's length-frequency figure. Every
text from a file is escaped (:func:`~motionstereo.report.html.e`).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

import numpy as np

from motionstereo import __version__
from motionstereo.errors import InputError
from motionstereo.io.atomic import write_text_atomic
from motionstereo.report import plots
from motionstereo.report.data import Rows, number, read_rows
from motionstereo.report.html import EMPTY_CELL, _code, _figure, e, page_start, table_html

#: the batch's status table and the pooled tables (as :mod:`motionstereo.batch.results`
#: names them)
STATUS_FILE = "batch.csv"
#: the pooled tracks' columns that are not metadata (the rest before ``first_t_s`` are)
_TRACK_TIME_COLUMNS = ("first_t_s", "last_t_s", "first_time", "last_time")
#: groups drawn in one box plot, at most (the table lists all)
MAX_PLOT_GROUPS = 40
#: the per-group size columns: (tracks.csv column, label)
SIZE_COLUMNS = (("width_mm", "width"), ("max_height_mm", "max height"),
                ("volume_mm3", "volume"))
NO_VALUE = "(none)"


@dataclass
class BatchFiles:
    """A batch root's files, as read.

    Attributes:
        root: the batch root.
        status: rows of ``batch.csv``.
        tracks: rows of the pooled ``tracks.csv`` (``None``: not written yet).
        objects: rows of the pooled ``objects.csv`` (``None``: not written yet).
        metadata: the metadata columns of the pooled tables, in order.
    """

    root: Path
    status: Rows
    tracks: Rows | None
    objects: Rows | None
    metadata: list[str]


def is_batch_root(folder: str | Path) -> bool:
    """Whether ``folder`` is a batch root (has ``batch.csv`` and no run's ``summary.json``)."""
    path = Path(folder)
    return (path / STATUS_FILE).is_file() and not (path / "summary.json").is_file()


def read_batch(root: str | Path) -> BatchFiles:
    """Read a batch root.

    Raises:
        InputError: no ``batch.csv`` there, or a table that cannot be read (naming it).
    """
    folder = Path(root)
    status = read_rows(folder / STATUS_FILE)
    if status is None:
        raise InputError("no batch.csv: not a batch root (`motionstereo batch ... --out ROOT` "
                         "writes it)", folder)
    tracks = read_rows(folder / "tracks.csv")
    objects = read_rows(folder / "objects.csv")
    metadata: list[str] = []
    header = _header(folder / "tracks.csv")
    if "clip_id" in header and "first_t_s" in header:
        metadata = header[header.index("clip_id") + 1:header.index("first_t_s")]
    return BatchFiles(folder, status, tracks, objects, metadata)


def _header(path: Path) -> list[str]:
    if not path.is_file():
        return []
    with open(path, encoding="utf-8") as fh:
        return next(csv.reader(fh), [])


def track_length_mm(row: dict[str, str]) -> float | None:
    """A pooled track's length: its whole views' median, else its model's (mm)."""
    value = number(row.get("length_mm"))
    return value if value is not None else number(row.get("model_length_mm"))


@dataclass
class GroupSizes:
    """The pooled tracks of one group.

    Attributes:
        key: the group's value ("(none)" for an empty cell).
        tracks: its tracks.
        lengths_mm: the lengths of those that have one.
        sizes: per size column, the values of the tracks that have one.
    """

    key: str
    tracks: int
    lengths_mm: np.ndarray
    sizes: dict[str, np.ndarray]


def group_sizes(tracks: Rows, by: str) -> list[GroupSizes]:
    """The pooled tracks grouped by a column's value, groups in first-seen order."""
    groups: dict[str, list[dict[str, str]]] = {}
    for row in tracks:
        groups.setdefault(row.get(by, "") or NO_VALUE, []).append(row)
    out = []
    for key, rows in groups.items():
        lengths = [track_length_mm(r) for r in rows]
        sizes = {}
        for col, _ in SIZE_COLUMNS:
            values = [number(r.get(col)) for r in rows]
            sizes[col] = np.array([v for v in values if v is not None], np.float64)
        out.append(GroupSizes(key, len(rows),
                              np.array([v for v in lengths if v is not None], np.float64),
                              sizes))
    return out


def median_iqr(values: np.ndarray) -> tuple[float, float] | None:
    """Median and interquartile range (None: no values)."""
    if values.size == 0:
        return None
    q1, med, q3 = np.percentile(values, [25, 50, 75])
    return float(med), float(q3 - q1)


def fmt_mm(value: float | None, digits: int = 1) -> str:
    """A number as the page shows it (``digits`` decimals; empty: :data:`EMPTY_CELL`)."""
    return EMPTY_CELL if value is None else f"{value:.{digits}f}"


def render_batch_page(batch: BatchFiles, *, version: str) -> str:
    """The batch report as HTML text."""
    attention: list[tuple[str, str]] = []
    summary = _summary(batch, attention)
    clips = _clips(batch, attention)
    sizes = _sizes(batch, attention)
    nav = "".join(f'<a href="#{k}">{e(v)}</a>' for k, v in (
        ("summary", "Summary"), ("clips", "Clips"), ("sizes", "Sizes by group")))
    folder = str(batch.root.resolve())
    return page_start(
        title=f"motionstereo batch report &ndash; {e(folder)}",
        heading="motionstereo batch report",
        subtitle_html=f'{len(batch.status)} clip(s) · <span class="path">{e(folder)}</span>',
        made_from="the batch's files (batch.csv, tracks.csv, objects.csv)", nav_html=nav,
        version=version) + f"""{_attention_box(attention)}{summary}{clips}{sizes}
</main>
<footer>The clip table shows batch.csv's cells unchanged; the sizes are computed from the
pooled tracks.csv. {EMPTY_CELL} = empty in the file (not measured).</footer>
</body>
</html>
"""


def _attention_box(items: list[tuple[str, str]]) -> str:
    labels = {"warning": "Warning", "absent": "Not in this report", "note": "Note",
              "ok": "OK"}
    if not any(level == "warning" for level, _ in items):
        items = [("ok", "Every clip of the batch finished."), *items]
    rows = "".join(f'<li class="{level}"><b>{e(labels[level])}:</b> {_code(e(text))}</li>'
                   for level, text in items)
    n_warn = sum(level == "warning" for level, _ in items)
    cls = "warning" if n_warn else "ok"
    return (f'<section id="attention" class="box {cls}" data-warnings="{n_warn}">'
            f"<h2>Read first</h2><ul>{rows}</ul></section>")


def _sum(rows: Rows, name: str) -> float | None:
    values = [number(r.get(name)) for r in rows]
    values = [v for v in values if v is not None]
    return float(sum(values)) if values else None


def _summary(batch: BatchFiles, attention: list[tuple[str, str]]) -> str:
    counts: dict[str, int] = {}
    for r in batch.status:
        counts[r.get("status", "")] = counts.get(r.get("status", ""), 0) + 1
    done = [r for r in batch.status if r.get("status") == "done"]
    for r in batch.status:
        if r.get("status") == "failed":
            attention.append(("warning", f"clip {r.get('clip_id', '')} failed: "
                              f"{r.get('reason', '') or 'no reason recorded'}"))
    unfinished = [r.get("clip_id", "") for r in batch.status
                  if r.get("status") in ("queued", "running")]
    if unfinished:
        attention.append(("warning", f"{len(unfinished)} clip(s) did not finish (queued or "
                          f"running: {', '.join(unfinished[:20])}"
                          f"{' ...' if len(unfinished) > 20 else ''}): the batch was stopped "
                          "or is still running; the pooled tables hold only the finished "
                          "clips. Run the same batch again to finish them."))
    if batch.tracks is None:
        attention.append(("absent", "no pooled tracks.csv in the batch root: the batch has "
                          "not finished once, so there are no sizes to show."))
    pooled = {r.get("clip_id", "") for r in batch.tracks or []}
    missing = [r.get("clip_id", "") for r in done
               if r.get("clip_id", "") not in pooled and (number(r.get("tracks")) or 0) > 0]
    if missing:
        attention.append(("warning", f"clip(s) done in batch.csv with tracks but without rows "
                          f"in the pooled tracks.csv: {', '.join(missing)} (the tables are "
                          "older than batch.csv: run the batch again)"))
    segmented = [r.get("clip_id", "") for r in done if (number(r.get("segments")) or 1) > 1]
    if segmented:
        attention.append(("note", f"segmented clip(s) {', '.join(segmented)}: see the note "
                          "of each in the clip table."))
    status_text = ", ".join(f"{k}: {v}" for k, v in counts.items())
    peak = [number(r.get("peak_rss_mb")) for r in batch.status]
    peak = [v for v in peak if v is not None]
    rows = [
        ("clips", "clips", str(len(batch.status)), f"{len(batch.status)} ({status_text})"),
        ("done", "clips done", str(counts.get("done", 0)), str(counts.get("done", 0))),
        ("failed", "clips failed", str(counts.get("failed", 0)), str(counts.get("failed", 0))),
    ]
    for key, label in (("pairs", "stereo pairs"), ("objects", "objects measured in the pairs"),
                       ("tracks", "tracked objects")):
        total = _sum(done, key)
        rows.append((key, f"{label} (finished clips)", "" if total is None else str(int(total)),
                     EMPTY_CELL if total is None else f"{int(total):,}"))
    duration = _sum(done, "duration_s")
    rows.append(("duration_s", "run time of the finished clips (their sum)",
                 "" if duration is None else f"{duration:.2f}",
                 EMPTY_CELL if duration is None else f"{duration:,.1f} s"))
    rows.append(("peak_rss_mb", "largest peak memory of a worker (batch.csv)",
                 f"{max(peak):.1f}" if peak else "",
                 f"{max(peak):,.1f} MiB" if peak else EMPTY_CELL))
    for key, table in (("pooled_tracks", batch.tracks), ("pooled_objects", batch.objects)):
        rows.append((key, f"rows of the pooled {key.split('_')[1]}.csv",
                     "" if table is None else str(len(table)),
                     f"{EMPTY_CELL} (not written)" if table is None else f"{len(table):,}"))
    body = "".join(f'<tr><th>{e(label)}</th><td data-key="{e(key)}" data-value="{e(value)}">'
                   f"{e(text)}</td></tr>" for key, label, value, text in rows)
    return (f'<section id="summary"><h2>Summary</h2><table class="kv" id="batch-summary">'
            f"{body}</table></section>")


def _clips(batch: BatchFiles, attention: list[tuple[str, str]]) -> str:
    links = []
    without = 0
    for r in batch.status:
        clip_id = r.get("clip_id", "")
        folder = batch.root / clip_id
        # a segmented clip's own report is its whole/ run's (else its segments')
        reports = next(([p] for p in (folder / "report.html", folder / "whole" / "report.html")
                        if p.is_file()), sorted((folder / "segments").glob("*/report.html")))
        if not clip_id or not reports:
            without += 1
            links.append(f'<span title="no report.html in its folder">{EMPTY_CELL}</span>')
            continue
        links.append(" ".join(
            f'<a href="{e(quote(str(p.relative_to(batch.root).as_posix())))}">'
            f'{e("report" if len(reports) == 1 else p.parent.name)}</a>' for p in reports))
    if without:
        attention.append(("absent", f"{without} clip(s) have no report.html of their own "
                          "(`motionstereo batch --report` writes them, or `motionstereo "
                          "report ROOT/<clip id>` one by one)."))
    columns = list(batch.status[0]) if batch.status else []
    return ('<section id="clips"><h2>Clips</h2><p class="caption">batch.csv, one row per '
            "clip; the first cell links to the clip's own report.</p>"
            + table_html(batch.status, table_id="batch-clips", columns=columns, lead=links)
            + "</section>")


def _sizes(batch: BatchFiles, attention: list[tuple[str, str]]) -> str:
    parts = ['<section id="sizes"><h2>Sizes by group</h2>']
    tracks = batch.tracks or []
    if not tracks:
        parts.append('<p class="box absent" id="no-sizes">No pooled tracks: nothing to '
                     "show.</p></section>")
        return "".join(parts)
    parts.append('<p class="caption">The pooled tracks.csv, grouped. Length: a track\'s '
                 "median over the pairs that see it whole, else its fused model's. Medians "
                 "and interquartile ranges (IQR) over the tracks with a value.</p>")
    overall = plots.length_frequency_plot(tracks)
    if overall is not None:
        parts.append(_figure(overall, "Length-frequency, all clips",
                             f"{sum(1 for r in tracks if track_length_mm(r) is not None)} "
                             f"tracks with a length, of {len(tracks)}.", "lengths-all"))
    for by in ["clip_id", *batch.metadata]:
        groups = group_sizes(tracks, by)
        parts.append(f'<h3 id="by-{e(by)}">By {e(by)}</h3>')
        parts.append(_group_table(groups, by))
        picture = _length_boxes(groups, by)
        if picture is not None:
            shown = min(len(groups), MAX_PLOT_GROUPS)
            extra = (f" The {shown} groups with the most tracks, of {len(groups)}."
                     if shown < len(groups) else "")
            parts.append(_figure(picture, f"Track length by {by}",
                                 "Box: quartiles; line: median; whiskers: 1.5 IQR; dots: "
                                 "tracks beyond." + extra, f"lengths-{by}"))
    parts.append("</section>")
    return "".join(parts)


def _group_table(groups: list[GroupSizes], by: str) -> str:
    head = ["group", "tracks", "with_length", "length_median_mm", "length_iqr_mm"]
    for col, _ in SIZE_COLUMNS:
        head += [_median_name(col)]
    rows = []
    for g in groups:
        length = median_iqr(g.lengths_mm)
        row = {"group": g.key, "tracks": str(g.tracks), "with_length": str(len(g.lengths_mm)),
               "length_median_mm": "" if length is None else fmt_mm(length[0]),
               "length_iqr_mm": "" if length is None else fmt_mm(length[1])}
        for col, _ in SIZE_COLUMNS:
            got = median_iqr(g.sizes[col])
            row[_median_name(col)] = "" if got is None else fmt_mm(got[0])
        rows.append(row)
    return table_html(rows, table_id=f"sizes-{by}", columns=head)


def _median_name(column: str) -> str:
    """``width_mm`` -> ``width_median_mm`` (the unit stays last)."""
    stem, unit = column.rsplit("_", 1)
    return f"{stem}_median_{unit}"


def _length_boxes(groups: list[GroupSizes], by: str) -> plots.Picture | None:
    """A box plot of the groups' track lengths (those with the most tracks)."""
    with_values = [g for g in groups if g.lengths_mm.size]
    if not with_values:
        return None
    shown = sorted(with_values, key=lambda g: -g.lengths_mm.size)[:MAX_PLOT_GROUPS]
    order = {g.key: i for i, g in enumerate(groups)}
    shown.sort(key=lambda g: order[g.key])
    fig = plots._figure(min(12.0, 3.0 + 0.45 * len(shown)), 3.0, layout="constrained")
    ax = fig.subplots()
    ax.boxplot([g.lengths_mm for g in shown], widths=0.6)
    ax.set_xticks(np.arange(1, len(shown) + 1),
                  [g.key if len(g.key) <= 14 else g.key[:13] + "\u2026" for g in shown],
                  rotation=30 if len(shown) > 6 else 0, fontsize=8)
    ax.set_xlabel(by)
    ax.set_ylabel("length (mm)")
    ax.grid(alpha=0.3, axis="y")
    return plots._uri(fig)


def write_batch_report(root: str | Path, *, path: str | Path | None = None) -> Path:
    """Write a batch root's ``report.html``.

    Args:
        root: the batch root (with ``batch.csv``).
        path: where to write it (default ``ROOT/report.html``).

    Returns:
        The report's path.

    Raises:
        ReportUnavailableError: matplotlib is not installed.
        InputError: not a batch root, or a table that cannot be read.
    """
    plots.require_matplotlib()
    batch = read_batch(root)
    target = Path(path) if path is not None else Path(root) / "report.html"
    return write_text_atomic(target, render_batch_page(batch, version=__version__))
