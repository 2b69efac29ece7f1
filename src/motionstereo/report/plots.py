"""The report's figures, drawn with matplotlib's Agg canvas and returned as data URIs.

matplotlib is an optional extra (``report``); :func:`require_matplotlib` says how to install
it. pyplot is never imported: each figure is a :class:`matplotlib.figure.Figure` on its own
Agg canvas, so a notebook's backend and global state are left alone.
"""

from __future__ import annotations

import base64
import io
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.report.data import Rows, column, number

#: how to get matplotlib, named by every message that lacks it
INSTALL_HINT = ("pip install 'motionstereo[report]' (or: pip install matplotlib)")

_DPI = 80
_DROPPED = "#d62728"
_MEASURED = "#1f77b4"
_OTHER = "#ff7f0e"


class ReportUnavailableError(InputError):
    """The report cannot be made here: matplotlib (the ``report`` extra) is missing."""


def require_matplotlib() -> None:
    """Import matplotlib or say how to install it.

    Raises:
        ReportUnavailableError: matplotlib is not installed.
    """
    try:
        import matplotlib  # noqa: F401
        from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401
    except ImportError as exc:
        raise ReportUnavailableError(f"the report needs matplotlib, which is not installed: "
                                f"{INSTALL_HINT}") from exc


def _figure(width_in: float, height_in: float, **kwargs: Any) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=_DPI, **kwargs)
    FigureCanvasAgg(fig)
    return fig


@dataclass(frozen=True)
class Picture:
    """A drawn figure: its ``data:`` URI and its size in pixels (so the page's layout does
    not move while it decodes).

    Attributes:
        uri: ``data:image/png;base64,...`` or ``data:image/jpeg;base64,...``.
        width_px, height_px: the image's size.
    """

    uri: str
    width_px: int
    height_px: int


def _uri(fig: Any, *, fmt: str = "png") -> Picture:
    """The figure as a ``data:`` URI (PNG for line plots, JPEG for images)."""
    buffer = io.BytesIO()
    # no metadata: the same figure is the same bytes, and names no web address
    options = ({"pil_kwargs": {"quality": 82, "optimize": True}} if fmt == "jpeg"
               else {"metadata": {"Software": None}})
    fig.savefig(buffer, format=fmt, dpi=_DPI, facecolor="white", **options)
    width, height = fig.canvas.get_width_height()
    mime = "image/jpeg" if fmt == "jpeg" else "image/png"
    return Picture(f"data:{mime};base64,{base64.b64encode(buffer.getvalue()).decode('ascii')}",
                   int(width), int(height))


def belt_motion_plot(frames: Rows) -> tuple[Picture, dict[str, int]] | None:
    """Belt speed and travel sigma over time, dropped frames marked.

    Args:
        frames: rows of ``frames.csv``.

    Returns:
        ``(picture, counts)`` with the counts of frames marked (``dropped`` frames missing
        before a frame, ``predicted`` frames whose travel was not measured, ``objects``
        frames measured on the objects); ``None`` when there are no frames.
    """
    t = column(frames, "t_s")
    if t.size == 0:
        return None
    speed = column(frames, "speed_mm_s")
    sigma = column(frames, "sigma_px")
    dropped = np.nan_to_num(column(frames, "dropped")).astype(int)
    source = np.array([r.get("source", "") for r in frames])
    predicted = source == "predicted"
    on_objects = np.array(["objects" in s for s in source])
    fig = _figure(14.5, 4.6, layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[3, 2])
    ax1.plot(t, speed, color=_MEASURED, lw=1.4, label="belt speed (smoothed track)")
    if on_objects.any():
        ax1.plot(t[on_objects], speed[on_objects], "o", ms=4, color=_OTHER,
                 label="travel measured on the objects")
    if predicted.any():
        ax1.plot(t[predicted], speed[predicted], "x", ms=5, color="0.4",
                 label="travel not measured (predicted)")
    drop_t = t[dropped > 0]
    for ax in (ax1, ax2):
        for x in drop_t:
            ax.axvline(x, color=_DROPPED, lw=1.0, alpha=0.55)
    if drop_t.size:
        top = np.nanmax(speed) if np.isfinite(speed).any() else 1.0
        ax1.plot(drop_t, np.full(drop_t.size, top), "v", color=_DROPPED, ms=7,
                 label=f"frame(s) dropped before ({int(dropped.sum())} in all)")
    finite = speed[np.isfinite(speed)]
    if finite.size:  # a steady belt's 0.1 % wobble must not fill the axis
        mid, span = float(np.median(finite)), float(np.ptp(finite))
        least = 0.05 * max(abs(mid), 1.0)
        if span < least:
            ax1.set_ylim(mid - least / 2, mid + least / 2)
    ax1.set_ylabel("belt speed (mm/s)")
    ax1.grid(alpha=0.3)
    ax1.legend(loc="lower left", fontsize=9, framealpha=0.85)
    ax2.plot(t, sigma, color="0.25", lw=1.0, marker=".", ms=3)
    ax2.set_ylabel("travel \u03c3 (px)")
    ax2.set_xlabel("time (s, corrected)")
    ax2.grid(alpha=0.3)
    counts = {"dropped": int(dropped.sum()), "frames_with_drops": int(drop_t.size),
              "predicted": int(predicted.sum()), "objects": int(on_objects.sum())}
    return _uri(fig), counts


def pairs_plot(pairs: Rows) -> Picture | None:
    """Per pair: valid pixels, baseline and objects found (status and disagreements marked).

    Args:
        pairs: rows of ``pairs.csv``.
    """
    x = column(pairs, "pair")
    if x.size == 0:
        return None
    valid = 100.0 * column(pairs, "valid_fraction")
    baseline = column(pairs, "baseline_mm")
    objects = column(pairs, "objects")
    ok = np.array([r.get("status", "") == "ok" for r in pairs])
    disagree = np.array([bool(r.get("segmentation_check", "").strip()) for r in pairs])
    fig = _figure(14.5, 5.0, layout="constrained")
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True, height_ratios=[3, 1.6, 1.6])
    width = 0.8 if x.size < 2 else 0.8 * float(np.min(np.diff(np.sort(x))) or 1.0)
    ax1.bar(x[ok], valid[ok], width=width, color=_MEASURED, label="status ok")
    if (~ok).any():
        ax1.bar(x[~ok], valid[~ok], width=width, color=_OTHER, label="other status")
    if disagree.any():
        ax1.plot(x[disagree], np.minimum(valid[disagree] + 4, 104), "*", color=_DROPPED,
                 ms=9, label="segmentation and geometry disagree")
    ax1.set_ylim(0, 122)
    ax1.set_yticks([0, 20, 40, 60, 80, 100])
    ax1.set_ylabel("valid pixels (%)")
    ax1.grid(alpha=0.3, axis="y")
    ax1.legend(loc="upper left", fontsize=9, framealpha=0.85, ncol=3)
    ax2.plot(x, baseline, ".-", color="0.3", ms=4)
    ax2.set_ylabel("baseline (mm)")
    ax2.grid(alpha=0.3)
    ax3.bar(x, objects, width=width, color="0.45")
    ax3.set_ylabel("objects")
    ax3.set_xlabel("pair")
    ax3.grid(alpha=0.3, axis="y")
    return _uri(fig)


#: width of a map thumbnail, px (a 1280x720 run's maps are halved)
MAP_WIDTH_PX = 560
#: a height map's pixels without a valid height (RGB)
INVALID_RGB = (200, 200, 200)


def _lut(name: str) -> np.ndarray:
    """``(256, 3)`` uint8 RGB of a matplotlib colour map."""
    import matplotlib as mpl

    return np.rint(mpl.colormaps[name](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)


def _jpeg(rgb: np.ndarray) -> Picture:
    height, width = rgb.shape[:2]
    if width > MAP_WIDTH_PX:
        size = (MAP_WIDTH_PX, max(1, round(height * MAP_WIDTH_PX / width)))
        rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
    ok, data = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]),
                            [cv2.IMWRITE_JPEG_QUALITY, 85])
    if not ok:
        raise InputError("cannot encode a map thumbnail")
    uri = f"data:image/jpeg;base64,{base64.b64encode(data.tobytes()).decode('ascii')}"
    return Picture(uri, int(rgb.shape[1]), int(rgb.shape[0]))


def map_pictures(colour_bgr: np.ndarray | None, height_mm: np.ndarray | None,
                 confidence_u8: np.ndarray | None, *, max_height_mm: float
                 ) -> dict[str, Picture]:
    """One pair's colour, height and confidence maps as JPEG thumbnails.

    Args:
        colour_bgr: ``(H, W, 3)`` uint8 (or ``(H, W)`` grey) left aligned frame.
        height_mm: ``(H, W)`` float height above the belt, mm, NaN invalid: viridis from 0 to
            ``max_height_mm``, :data:`INVALID_RGB` where invalid.
        confidence_u8: ``(H, W)`` uint8, 255 = confidence 1: magma from 0 to 1.
        max_height_mm: top of the height scale, mm.

    Returns:
        ``{"colour", "height", "confidence"}`` -> picture, for the maps given.
    """
    out: dict[str, Picture] = {}
    if colour_bgr is not None:
        rgb = (colour_bgr[..., ::-1] if colour_bgr.ndim == 3
               else np.repeat(colour_bgr[..., None], 3, axis=2))
        out["colour"] = _jpeg(rgb)
    if height_mm is not None:
        valid = np.isfinite(height_mm)
        steps = np.clip(np.nan_to_num(height_mm) / max(max_height_mm, 1e-6), 0.0, 1.0)
        rgb = _lut("viridis")[np.rint(steps * 255).astype(np.uint8)]
        rgb[~valid] = INVALID_RGB
        out["height"] = _jpeg(rgb)
    if confidence_u8 is not None:
        out["confidence"] = _jpeg(_lut("magma")[np.asarray(confidence_u8, np.uint8)])
    return out


def scale_css(name: str) -> str:
    """A CSS ``linear-gradient`` of a colour map, left (0) to right (1)."""
    lut = _lut(name)
    stops = ", ".join(f"rgb({r},{g},{b}) {100 * i / 255:.0f}%"
                      for i, (r, g, b) in enumerate(lut) if i % 32 == 0 or i == 255)
    return f"linear-gradient(to right, {stops})"


#: the per-pair measurements drawn per track: (objects.csv column, tracks.csv column of the
#: median, tracks.csv column of the model's size, axis label, scale to the axis unit)
SIZE_PANELS = (
    ("length_mm", "length_mm", "model_length_mm", "length (mm)", 1.0),
    ("width_mm", "width_mm", "model_width_mm", "width (mm)", 1.0),
    ("max_height_mm", "max_height_mm", "model_height_mm", "max. height (mm)", 1.0),
    ("volume_mm3", "volume_mm3", "model_volume_mm3", "volume (cm\u00b3)", 1e-3),
)


def track_sizes_plot(objects: Rows, tracks: Rows | None, *, max_tracks: int = 40
                     ) -> tuple[Picture, list[int]] | None:
    """Per track, the spread of its per-pair sizes, with the track's median and its model.

    Args:
        objects: rows of ``objects.csv`` (one per object and pair).
        tracks: rows of ``tracks.csv`` (``None``: no medians or models drawn).
        max_tracks: draw at most this many tracks (those seen in the most pairs).

    Returns:
        ``(picture, track ids drawn)``; ``None`` when there are no objects.
    """
    by_track: dict[int, list[dict[str, str]]] = {}
    for row in objects:
        tid = number(row.get("track_id"))
        if tid is not None:
            by_track.setdefault(int(tid), []).append(row)
    if not by_track:
        return None
    shown = sorted(sorted(by_track, key=lambda k: -len(by_track[k]))[:max_tracks])
    track_rows = {int(number(r.get("track_id")) or -1): r for r in tracks or []}
    width = min(12.5, 4.0 + 0.35 * len(shown))
    fig = _figure(max(width, 7.0) if len(shown) > 6 else 10.0, 5.6, layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    xs = np.arange(len(shown))
    rng = np.random.default_rng(0)
    for ax, (col, median_col, model_col, label, scale) in zip(axes, SIZE_PANELS, strict=True):
        for i, tid in enumerate(shown):
            rows = by_track[tid]
            values = np.array([number(r.get(col)) or np.nan for r in rows]) * scale
            whole = np.array([r.get("whole_in_view", "").strip().lower() == "true"
                              for r in rows])
            jitter = xs[i] + rng.uniform(-0.18, 0.18, len(rows))
            ax.plot(jitter[whole], values[whole], "o", ms=4, color=_MEASURED, alpha=0.8,
                    label="one pair, object whole in view" if i == 0 else None)
            ax.plot(jitter[~whole], values[~whole], "o", ms=4, mfc="none", color="0.55",
                    label="one pair, object cut by the view" if i == 0 else None)
            row = track_rows.get(tid)
            med = number(row.get(median_col)) if row else None
            if med is not None:
                ax.plot([xs[i] - 0.32, xs[i] + 0.32], [med * scale] * 2, "-", color="k",
                        lw=2.2, label="track median (tracks.csv)" if i == 0 else None)
            model = number(row.get(model_col)) if row else None
            if model is not None:
                ax.plot(xs[i], model * scale, "D", color=_DROPPED, ms=6,
                        label="fused model" if i == 0 else None)
        ax.set_ylabel(label)
        ax.set_xticks(xs, [str(t) for t in shown], fontsize=8 if len(shown) > 15 else 9)
        ax.set_xlabel("track")
        ax.grid(alpha=0.3, axis="y")
        ax.set_xlim(-0.6, len(shown) - 0.4)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=9,
               frameon=False)
    return _uri(fig), shown


def length_frequency_plot(tracks: Rows) -> Picture | None:
    """Length–frequency of the tracked objects (each track's median length over its whole
    views, else its model's length).

    Args:
        tracks: rows of ``tracks.csv``.
    """
    lengths = []
    for r in tracks:
        value = number(r.get("length_mm"))
        lengths.append(value if value is not None else number(r.get("model_length_mm")))
    values = np.array([v for v in lengths if v is not None])
    if values.size == 0:
        return None
    lo = 10.0 * np.floor(values.min() / 10.0)
    hi = 10.0 * np.ceil(values.max() / 10.0 + 1e-9)
    bins = np.arange(lo, max(hi, lo + 10.0) + 1e-9, 10.0)
    fig = _figure(min(12.0, 4.0 + 0.25 * len(bins)), 2.6, layout="constrained")
    ax = fig.subplots()
    ax.hist(values, bins=bins, color=_MEASURED, edgecolor="white")
    step = max(1, int(np.ceil(len(bins) / 16)))
    ax.set_xticks(bins[::step])
    ax.set_xlabel("length (mm, 10 mm classes)")
    ax.set_ylabel("objects")
    ax.yaxis.get_major_locator().set_params(integer=True)
    ax.grid(alpha=0.3, axis="y")
    return _uri(fig)
