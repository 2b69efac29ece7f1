"""Damaged copies of a clip, for the tests of what a run says about them."""

from __future__ import annotations

from pathlib import Path


def truncated_copy(video: Path, folder: Path, *, keep: float = 0.75) -> Path:
    """``folder/cut.mp4``: ``video`` remuxed with its index first (``faststart``) and then cut
    to ``keep`` of its bytes, so that it declares more frames than it holds (a recording cut
    short whose index survived)."""
    import av

    fast, cut = folder / "fast.mp4", folder / "cut.mp4"
    with av.open(str(video)) as src, \
            av.open(str(fast), "w", options={"movflags": "faststart"}) as dst:
        stream = dst.add_stream_from_template(src.streams.video[0])
        for packet in src.demux(src.streams.video[0]):
            if packet.dts is not None:
                packet.stream = stream
                dst.mux(packet)
    data = fast.read_bytes()
    cut.write_bytes(data[: int(len(data) * keep)])
    return cut
