"""Interlaced frames: a field made whole, and which field a moving belt says came first.

The frames are built from a random texture moved along the rows by a known travel per
frame: a progressive frame shows it at one instant, an interlaced one shows its even rows
at the frame's instant and its odd rows half an interval later (top field first) or
earlier (bottom field first).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.video.interlace import detect_interlace, field_frame

TRAVEL_PX = 9.0  # per frame


def _texture(seed: int = 3, size: tuple[int, int] = (160, 400)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = rng.normal(128, 40, size).astype(np.float32)
    return cv2.GaussianBlur(noise, (0, 0), 1.2)


def _at(texture: np.ndarray, shift_px: float, width: int = 240) -> np.ndarray:
    """The texture seen ``shift_px`` further on (sub-pixel, along the rows)."""
    h = texture.shape[0]
    move = np.float32([[1, 0, shift_px], [0, 1, 0]])
    return cv2.warpAffine(texture, move, (width, h), flags=cv2.INTER_CUBIC)


def _clip(order: str | None, frames: int = 8, speed_px: float = TRAVEL_PX) -> list[np.ndarray]:
    texture = _texture()
    out = []
    for k in range(frames):
        first, later = _at(texture, k * speed_px), _at(texture, (k + 0.5) * speed_px)
        frame = first.copy()
        if order == "top-first":
            frame[1::2] = later[1::2]
        elif order == "bottom-first":
            frame = later.copy()
            frame[1::2] = first[1::2]
        out.append(np.clip(frame, 0, 255).astype(np.uint8))
    return out


def test_a_field_made_whole_keeps_its_rows_and_interpolates_the_others() -> None:
    rows = np.arange(40, dtype=np.float32)[:, None] * 3.0 + np.zeros((1, 7), np.float32)
    ramp = rows.astype(np.uint8)
    for parity in (0, 1):
        whole = field_frame(ramp, parity)
        assert whole.dtype == np.uint8 and whole.shape == ramp.shape
        assert np.array_equal(whole[parity::2], ramp[parity::2])
        # a vertical ramp is linear: the 4-tap kernel and the border's 2 taps restore it,
        # bar the one border row that has a single neighbour
        inner = np.arange(1, 39)
        assert np.abs(whole[inner].astype(int) - ramp[inner].astype(int)).max() <= 1
    colour = np.dstack([ramp, ramp, ramp])
    assert field_frame(colour, 1).shape == colour.shape


def test_a_field_of_a_bad_frame_is_refused() -> None:
    with pytest.raises(InputError, match="parity"):
        field_frame(np.zeros((4, 4), np.uint8), 2)
    with pytest.raises(InputError, match="2 rows"):
        field_frame(np.zeros((1, 4), np.uint8), 0)


@pytest.mark.parametrize("order", ["top-first", "bottom-first", None])
def test_the_field_order_is_told_from_the_belt_motion(order: str | None) -> None:
    found = detect_interlace(_clip(order))
    assert found.frames_used == 7
    assert found.frame_shift_px == pytest.approx(TRAVEL_PX, abs=0.2)
    if order is None:
        assert found.order == "progressive"
        assert abs(found.field_ratio) < 0.05
    else:
        assert found.order == order
        expected = 0.5 if order == "top-first" else -0.5
        assert found.field_ratio == pytest.approx(expected, abs=0.05)


def test_a_belt_that_does_not_move_cannot_tell() -> None:
    found = detect_interlace(_clip("top-first", speed_px=0.5))
    assert found.order is None and found.field_ratio is None and found.frames_used == 0


def test_only_the_region_given_is_looked_at() -> None:
    frames = _clip("top-first")
    # the moving belt on the left, a wide still textured surround on the right: over the
    # whole frame the still part wins the correlation and nothing can be told
    still = np.clip(_texture(9, (160, 720)) * 2 - 128, 0, 255).astype(np.uint8)
    wide = [np.hstack([f, still]) for f in frames]
    assert detect_interlace(wide).order is None
    assert detect_interlace(wide, region=(0, 0, 240, 160)).order == "top-first"
    # a region starting on an odd row still counts the fields by the frame's rows
    assert detect_interlace(wide, region=(0, 3, 240, 150)).order == "top-first"


def _folder(tmp_path, frames: list[np.ndarray], fps: float = 25.0):
    from motionstereo.video.source import open_source

    for i, frame in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"{i:04d}.png"), frame)
    return open_source(tmp_path, fps=fps)


def test_a_run_follows_the_frames_and_says_so_when_told_otherwise(tmp_path) -> None:
    from motionstereo.video.interlace import decide_interlace

    source = _folder(tmp_path, _clip("top-first"))
    auto = decide_interlace(source, "auto")
    assert auto.used == "top-first" and auto.warning is None
    assert auto.field_offset_s == pytest.approx(0.02)  # half of 1/25 s
    assert "top field first, detected" in auto.note
    told = decide_interlace(source, "progressive")
    assert told.used == "progressive" and told.field_offset_s is None and told.note is None
    assert str(tmp_path) in told.warning and "read top-first" in told.warning
    other = decide_interlace(source, "bottom-first")
    assert other.used == "bottom-first" and "read top-first" in other.warning
    assert decide_interlace(source, "top-first").warning is None
    with pytest.raises(InputError, match="interlace must be one of"):
        decide_interlace(source, "weave")


def test_progressive_frames_stay_as_they_are(tmp_path) -> None:
    from motionstereo.video.interlace import decide_interlace

    decision = decide_interlace(_folder(tmp_path, _clip(None)), "auto")
    assert decision.used == "progressive" and decision.warning is None
    assert decision.to_dict()["detected"] == "progressive"


def test_the_commands_that_do_not_weave_read_the_first_field_at_its_instant(tmp_path) -> None:
    from motionstereo.video.interlace import FirstFieldSource, first_fields

    frames = _clip("bottom-first")
    source = _folder(tmp_path, frames)
    read, decision = first_fields(source, "auto")
    assert isinstance(read, FirstFieldSource) and not decision.woven
    assert "first field alone" in decision.note
    assert decision.to_dict()["frames_from"] == "the first field alone, made whole"
    times, fields = read.read_all()
    assert np.allclose(times, np.arange(len(frames)) / 25.0)
    assert read.stats.frames == len(frames)
    texture = _texture()
    for k, colour in enumerate(fields):
        field = colour[..., 0]  # (the PNGs are read as BGR)
        assert np.array_equal(field[1::2], frames[k][1::2])  # the bottom field, first
        # its other rows: the texture at the frame's own instant, not half a frame later
        at_frame = np.clip(_at(texture, k * TRAVEL_PX), 0, 255)
        later = np.clip(_at(texture, (k + 0.5) * TRAVEL_PX), 0, 255)
        inner = (slice(4, -4), slice(int(TRAVEL_PX * k) + 4, None))  # (the shift's border)
        off_now = np.abs(field[inner].astype(float) - at_frame[inner]).mean()
        assert off_now < 0.5 * np.abs(frames[k][inner].astype(float) - at_frame[inner]).mean()
        assert off_now < 0.5 * np.abs(field[inner].astype(float) - later[inner]).mean()
    (tmp_path / "progressive").mkdir()
    same, kept = first_fields(_folder(tmp_path / "progressive", _clip(None)), "auto")
    assert kept.used == "progressive" and not isinstance(same, FirstFieldSource)


def test_a_belt_that_starts_stopped_is_waited_for(tmp_path) -> None:
    """A clip whose belt stands still at first (start-up) is read until it moves: judged on
    its first frames alone, an interlaced clip read as progressive, with no word."""
    from motionstereo.video.interlace import decide_interlace

    frames = _clip("top-first", frames=24, speed_px=0.0) + _clip("top-first", frames=8)
    found = detect_interlace(frames)
    assert found.order == "top-first" and found.frames_used == 7
    (tmp_path / "still").mkdir()
    still = decide_interlace(_folder(tmp_path / "still", frames[:24]), "auto")
    assert still.used == "progressive" and "could not be told" in still.undetermined
    assert decide_interlace(_folder(tmp_path / "still", frames[:24]), "top-first"
                            ).undetermined is None  # told: nothing to doubt
    assert decide_interlace(_folder(tmp_path, frames), "auto").undetermined is None
