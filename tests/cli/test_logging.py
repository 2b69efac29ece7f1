"""Logging and progress (issue 16, item 4): one progress reporter for every stage, plain
lines off a terminal and one refreshing line on one, ``--quiet``, ``--verbose``,
``--log-file``, and a library that stays silent until its user configures logging.

The commands run for real on a small rendered clip (320x180) and their output is compared
with the files they wrote; the reporter's timing rules are checked with a fake clock.
"""

from __future__ import annotations

import csv
import io
import logging
import os
import pty
import re
import select
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
import yaml

from motionstereo.belt.geometry import save_belt
from motionstereo.cli import main
from motionstereo.log import ProgressReporter, configure_logging, reset_logging
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry
from tests.helpers.video_cuts import truncated_copy

#: the lab-sd rig at a quarter of its pixels, one blur sample: a clip renders in ~1 s
TINY_SCENE = {"base": "lab-sd", "name": "tiny", "camera": {
    "image_size": [320, 180], "focal_px": [250.0, 250.0],
    "principal_point_px": [160.45, 89.325], "motion_blur_samples": 1}}
FRAMES = 12

#: a progress line: "LABEL: DONE[/TOTAL] UNIT..."
PROGRESS = re.compile(r"^(?P<label>[\w-]+): (?P<done>\d+)(?:/(?P<total>\d+))? "
                      r"(?P<unit>frames?|pairs?)(?P<rest>\b.*)$")
#: a log-file record
RECORD = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3} "
                    r"(?P<level>DEBUG|INFO|WARNING|ERROR) (?P<name>motionstereo[\w.]*): "
                    r"(?P<message>.*)$")


def _progress(text: str, label: str) -> list[tuple[int, int | None, str]]:
    """``(done, total, line)`` of each of ``label``'s progress lines in ``text``."""
    found = []
    for line in text.splitlines():
        m = PROGRESS.match(line)
        if m and m["label"] == label:
            found.append((int(m["done"]), int(m["total"]) if m["total"] else None, line))
    return found


def _assert_increasing(lines: list[tuple[int, int | None, str]]) -> None:
    done = [d for d, _, _ in lines]
    assert len(done) >= 3, lines
    assert done == sorted(set(done)), done  # strictly increasing


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("scene") / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY_SCENE))
    return path


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory, scene_file: Path) -> Path:
    folder = tmp_path_factory.mktemp("clip")
    render_clip(load_scene(str(scene_file), {"frames": FRAMES}), folder)
    save_belt(true_belt_geometry(folder), folder / "belt.yaml", embed_camera=True)
    return folder


@pytest.fixture(scope="module")
def truncated(clip: Path) -> Path:
    """The clip with its index first and its last quarter cut off: it declares more frames
    than it holds, which the video source warns about."""
    return truncated_copy(clip / "clip.mp4", clip)


def _belt_motion(video: Path, clip: Path, out: Path, *extra: str) -> list[str]:
    return ["belt-motion", str(video), "--camera", str(clip / "camera.yaml"), "--belt",
            str(clip / "belt.yaml"), "--out", str(out), "--no-cross-check", *extra]


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# -- the commands, off a terminal ---------------------------------------------------------

def test_synth_progress_is_plain_increasing_lines(scene_file: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "clip"
    assert main(["synth", str(scene_file), str(out), "--frames", "10"]) == 0
    captured = capsys.readouterr()
    assert "\r" not in captured.err
    lines = _progress(captured.err, "synth")
    _assert_increasing(lines)
    assert all(total == 10 for _, total, _ in lines)
    assert lines[-1][2].startswith("synth: 10/10 frames in ")
    running = [line for _, _, line in lines[1:-1]]
    assert running and all(re.fullmatch(r"synth: \d+/10 frames, [\d.]+ frames/s, eta [\d.]+ s",
                                        line) for line in running), running
    assert not re.search(r"frames: \d+ frames", captured.err)  # the unit is said once
    # the final result stays on stdout, the progress does not go there
    assert "rendered tiny: 10 frames in" in captured.out
    assert not _progress(captured.out, "synth")
    assert len(_csv_rows(out / "truth" / "frames.csv")) == 10 == lines[-1][0]


@pytest.mark.slow
def test_belt_motion_through_a_pipe_and_its_log_file(clip: Path, tmp_path: Path) -> None:
    """A real process whose stderr is a pipe: plain lines, no carriage return, and the same
    lines, with timestamps, in the log file."""
    log = tmp_path / "belt-motion.log"
    out = tmp_path / "motion.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "motionstereo",
         *_belt_motion(clip / "clip.mp4", clip, out, "--log-file", str(log))],
        capture_output=True, timeout=300, check=False)  # bytes: a text pipe would hide \r
    assert proc.returncode == 0, proc.stderr.decode()
    assert b"\r" not in proc.stderr
    err = proc.stderr.decode()
    lines = _progress(err, "belt-motion")
    _assert_increasing(lines)
    assert all(total == FRAMES for _, total, _ in lines)
    assert lines[-1][2].startswith(f"belt-motion: {FRAMES}/{FRAMES} frames in ")
    assert len(_csv_rows(out)) == FRAMES  # what the progress counted is what was written
    assert not [line for line in err.splitlines() if line.startswith("debug:")]

    data = log.read_bytes()
    assert b"\r" not in data
    records = [RECORD.match(line) for line in data.decode().splitlines()]
    assert records and all(records), data.decode()
    assert records[0]["message"].startswith("motionstereo ")  # the command line, first
    assert "belt-motion" in records[0]["message"]
    assert {r["level"] for r in records} == {"INFO"}  # no DEBUG without -v
    logged = [r["message"] for r in records if r["name"] == "motionstereo.progress"]
    assert logged == [line for _, _, line in lines]  # the very lines stderr showed
    stamps = [line[:23] for line in data.decode().splitlines()]
    assert stamps == sorted(stamps)


@pytest.mark.parametrize("where", ["before", "after"])
def test_quiet_keeps_warnings_and_errors_only(clip: Path, truncated: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str],
                                              where: str) -> None:
    command = _belt_motion(truncated, clip, tmp_path / "m.csv")
    # by default: progress, and the truncated file's warning on stderr
    assert main(command) == 0
    loud = capsys.readouterr()
    assert _progress(loud.err, "belt-motion")
    warning = [line for line in loud.err.splitlines()
               if line.startswith("warning: ") and "declares 12 frames but only" in line]
    assert len(warning) == 1 and str(truncated) in warning[0]
    rows = len(_csv_rows(tmp_path / "m.csv"))
    assert 2 <= rows < FRAMES and f"only {rows} could be read" in warning[0]

    quiet = ["-q", *command] if where == "before" else [*command, "--quiet"]
    assert main(quiet) == 0
    hushed = capsys.readouterr()
    assert not _progress(hushed.err, "belt-motion")
    assert warning[0] in hushed.err.splitlines()  # the warning, word for word
    assert all(line.startswith("warning: ") for line in hushed.err.splitlines())
    assert f"{tmp_path / 'm.csv'}: {rows} frames" in hushed.out  # the result still printed

    missing = _belt_motion(tmp_path / "nope.mp4", clip, tmp_path / "x.csv")
    assert main(["--quiet", *missing] if where == "before" else [*missing, "-q"]) == 1
    errors = capsys.readouterr().err.splitlines()
    assert len(errors) == 1 and errors[0].startswith("motionstereo belt-motion: error: ")
    assert "nope.mp4" in errors[0]


def test_the_log_file_gets_the_error_line(clip: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "run.log"
    command = _belt_motion(tmp_path / "nope.mp4", clip, tmp_path / "m.csv")
    assert main(["--log-file", str(log), *command]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "nope.mp4" in err[0] and "Traceback" not in err[0]
    first = [RECORD.match(line) for line in log.read_text().splitlines()]
    assert all(first) and first[-1]["level"] == "ERROR" and first[-1]["message"] == err[0]
    # a second command appends to the same file
    assert main([*command, "--log-file", str(log)]) == 1
    capsys.readouterr()
    again = [RECORD.match(line) for line in log.read_text().splitlines()]
    assert len(again) == 2 * len(first) and again[-1]["message"] == err[0]


def test_a_log_file_in_a_missing_folder_is_refused_by_name(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "no-such-folder"
    with pytest.raises(SystemExit) as stop:
        main(["--log-file", str(folder / "x.log"), "synth", "lab-sd", str(tmp_path / "c")])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "--log-file" in err and f"the folder {folder} does not exist" in err
    assert not folder.exists() and not (tmp_path / "c").exists()
    with pytest.raises(SystemExit):
        main(["synth", "lab-sd", str(tmp_path / "c"), "--log-file", str(tmp_path)])
    assert f"{tmp_path} is a folder" in capsys.readouterr().err


def test_verbose_adds_debug_lines(clip: Path, tmp_path: Path,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "v.log"
    out = tmp_path / "m.csv"
    assert main(["-v", *_belt_motion(clip / "clip.mp4", clip, out, "--log-file", str(log))]) == 0
    err = capsys.readouterr().err
    debug = [re.fullmatch(r"debug: frame (\d+): t ([\d.]+) s, travel ([\d.-]+) \+- [\d.]+ px "
                          r"\((\w+)\)", line) for line in err.splitlines()
             if line.startswith("debug: ")]
    assert len(debug) == FRAMES - 1 and all(debug), err
    rows = _csv_rows(out)
    for m in debug:  # what the debug lines say is what the CSV holds
        row = rows[int(m[1])]
        assert float(m[3]) == pytest.approx(float(row["travel_px"]), abs=6e-4)
        assert m[4] == row["source"]
    records = [RECORD.match(line) for line in log.read_text().splitlines()]
    assert sum(r["level"] == "DEBUG" for r in records) == FRAMES - 1
    assert _progress(err, "belt-motion")  # -v keeps the progress


@pytest.mark.slow
def test_run_reports_frames_pairs_and_models(clip: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    import json

    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / ".lock").write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname(),
                                           "command": "run", "started": "earlier"}))
    assert main(["run", str(clip / "clip.mp4"), "--camera", str(clip / "camera.yaml"),
                 "--belt", str(clip / "belt.yaml"), "--out", str(out), "--no-clouds",
                 "--verbose"]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    # a library note (io.lock) reaches the command's stderr
    assert f"note: {out} was locked by a run that is gone" in err
    summary = json.loads((out / "summary.json").read_text())
    frames = _progress(err, "run")
    _assert_increasing(frames)
    assert frames[-1][2].startswith(f"run: {summary['frames']}/{FRAMES} frames in ")
    models = _progress(err, "models")
    assert models[-1][2].startswith(f"models: {summary['pairs']}/{summary['pairs']} pairs in ")
    pairs = [line for line in err.splitlines() if re.match(r"debug: pair \d+: frames ", line)]
    assert len(pairs) == summary["pairs"] > 0
    assert not re.search(r"frames: \d+ frames", err)


# -- a terminal ----------------------------------------------------------------------------

@pytest.mark.slow
def test_a_terminal_gets_one_refreshing_line(scene_file: Path, tmp_path: Path) -> None:
    frames = 30
    argv = [sys.executable, "-m", "motionstereo", "synth", str(scene_file),
            str(tmp_path / "clip"), "--frames", str(frames)]
    pid, fd = pty.fork()
    if pid == 0:  # the child: stdout and stderr are the terminal
        try:
            os.execv(sys.executable, argv)
        finally:
            os._exit(127)
    chunks, deadline = [], time.monotonic() + 240
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([fd], [], [], 1.0)
            if not ready:
                continue
            try:
                chunk = os.read(fd, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        _, status = os.waitpid(pid, 0)
        os.close(fd)
    assert os.waitstatus_to_exitcode(status) == 0
    text = b"".join(chunks).decode()
    line, _, rest = text.partition("\r\n")  # the terminal writes a newline as \r\n
    draws = [d.rstrip(" ") for d in line.split("\r")[1:]]
    found = [PROGRESS.match(d) for d in draws]
    assert len(draws) >= 2 and all(m and m["label"] == "synth" for m in found), draws
    done = [int(m["done"]) for m in found]
    assert done == sorted(set(done)) and done[-1] == frames
    final = re.fullmatch(rf"synth: {frames}/{frames} frames in ([\d.]+) s \([\d.]+ frames/s\)",
                         draws[-1])
    assert final, draws[-1]
    elapsed_s = float(final[1])
    assert len(draws) <= 5 * elapsed_s + 2  # at most five redraws a second
    assert "\r" not in rest.replace("\r\n", "\n")  # one refreshing line, then plain output
    assert f"rendered tiny: {frames} frames in" in rest


# -- the reporter's rules, with a fake clock ----------------------------------------------

class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture
def configured():
    """``configure_logging`` onto a given stream, undone afterwards."""
    def configure(stream: io.StringIO, **kwargs) -> io.StringIO:
        configure_logging(verbosity=kwargs.pop("verbosity", 0),
                          log_file=kwargs.pop("log_file", None), stream=stream)
        return stream

    yield configure
    reset_logging()


def test_plain_lines_at_each_tenth_and_every_30_s(configured) -> None:
    stream = configured(io.StringIO())
    clock = _Clock()
    progress = ProgressReporter("run", clock=clock)
    for done in range(1, 101):  # 2 pairs/s
        clock.t += 0.5
        progress("pairs", done, 100)
    expected = [f"run: {k}/100 pairs, 2.0 pairs/s, eta "
                + (f"{(100 - k) / 2:.0f} s" if k <= 80 else f"{(100 - k) / 2:.1f} s")
                for k in range(10, 100, 10)]
    assert stream.getvalue().splitlines() == [*expected, "run: 100/100 pairs in 50 s "
                                              "(2.0 pairs/s)"]
    progress.close()  # the end was said already
    assert len(stream.getvalue().splitlines()) == 10

    unknown = io.StringIO()
    configured(unknown)
    clock.t = 0.0
    progress = ProgressReporter("run-binocular", clock=clock)
    for done in range(1, 15):  # one pair every 7 s, total unknown
        clock.t += 7.0
        progress("pairs", done, None)
    progress.close()
    assert unknown.getvalue().splitlines() == [
        "run-binocular: 6 pairs, 0.14 pairs/s",  # 42 s: the first 30 s after 7 s
        "run-binocular: 11 pairs, 0.14 pairs/s",  # 77 s
        "run-binocular: 14 pairs in 1 min 38 s (0.14 pairs/s)"]


def test_a_terminal_line_is_throttled_and_messages_interrupt_it_cleanly(
        configured, tmp_path: Path) -> None:
    log = tmp_path / "tty.log"
    stream = configured(_Terminal(), log_file=log)
    clock = _Clock()
    with ProgressReporter("run", clock=clock) as progress:
        for done in range(1, 33):  # 16 updates a second for 2 s (1/16 s: exact in binary)
            clock.t = done / 16
            progress("frames", done, 32)
    text = stream.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n")
    draws = [d.rstrip(" ") for d in text[:-1].split("\r")[1:]]  # padded over longer ones
    # the first update, then the first one 0.2 s after the last redraw, then the end: 9
    # redraws, not 32
    assert [int(PROGRESS.match(d)["done"]) for d in draws] == [1, 5, 9, 13, 17, 21, 25, 29, 32]
    assert draws[0] == "run: 1/32 frames"
    assert draws[-1] == "run: 32/32 frames in 2.0 s (16 frames/s)"
    # the log file has the plain lines at each tenth, not the redraws
    logged = [RECORD.match(line)["message"] for line in log.read_text().splitlines()]
    assert [int(PROGRESS.match(m)["done"]) for m in logged] == [4, 7, 10, 13, 16, 20, 23, 26,
                                                                 29, 32]
    assert logged[-1] == draws[-1] and "\r" not in log.read_text()

    stream.seek(0)
    stream.truncate()
    progress = ProgressReporter("run", clock=clock)
    progress("frames", 1, 10)
    logging.getLogger("motionstereo.test").warning("careful")
    clock.t += 0.01  # within the 0.2 s, but the line was blanked: drawn again at once
    progress("frames", 2, 10)
    progress.close()
    lines = stream.getvalue().split("\n")
    assert lines[0].split("\r")[-1] == "warning: careful"  # on a line of its own
    assert lines[0].split("\r")[-2].strip() == ""  # the progress line was blanked first
    assert lines[1].split("\r")[1].startswith("run: 2/10 frames")
    assert lines[1].split("\r")[-1].startswith("run: 2/10 frames in ")


def test_quiet_draws_nothing_and_verbose_shows_debug(configured) -> None:
    stream = configured(_Terminal(), verbosity=-1)
    progress = ProgressReporter("run")
    for done in range(1, 11):
        progress("frames", done, 10)
    progress.close()
    logging.getLogger("motionstereo.x").info("note: hidden")
    logging.getLogger("motionstereo.x").debug("hidden too")
    logging.getLogger("motionstereo.x").warning("shown")
    assert stream.getvalue() == "warning: shown\n"
    loud = configured(io.StringIO(), verbosity=2)
    logging.getLogger("motionstereo.x").debug("detail %d", 3)
    logging.getLogger("motionstereo.x").info("note: said")
    assert loud.getvalue() == "debug: detail 3\nnote: said\n"


def test_python_warnings_become_warning_lines(configured) -> None:
    stream = configured(io.StringIO())
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.warn("the belt looks odd", stacklevel=1)
        warnings.warn("x", RuntimeWarning, stacklevel=1)
    lines = stream.getvalue().splitlines()
    assert lines[0] == "warning: the belt looks odd"
    assert re.fullmatch(r"warning: RuntimeWarning: x \(test_logging\.py:\d+\)", lines[1])


def test_the_library_is_silent_until_logging_is_configured() -> None:
    """A program that uses the library and configures no logging sees nothing on stderr, not
    even a warning record (Python's last-resort handler would print it, were there no
    NullHandler); once it configures logging, it gets the notes and the progress lines."""
    code = ("import logging, sys\n"
            "import motionstereo\n"
            "from motionstereo.log import ProgressReporter\n"
            "if sys.argv[1] == 'configured':\n"
            "    logging.basicConfig(level=logging.INFO, format='%(name)s: %(message)s')\n"
            "logging.getLogger('motionstereo.io.lock').warning('a library warning')\n"
            "logging.getLogger('motionstereo.io.lock').info('note: a library note')\n"
            "progress = ProgressReporter('run')\n"
            "for done in range(1, 11):\n"
            "    progress('frames', done, 10)\n"
            "progress.close()\n")
    silent = subprocess.run([sys.executable, "-c", code, "plain"], capture_output=True,
                            timeout=120, check=True)
    assert silent.stderr == b"" and silent.stdout == b""
    told = subprocess.run([sys.executable, "-c", code, "configured"], capture_output=True,
                          timeout=120, check=True).stderr.decode().splitlines()
    assert told[:2] == ["motionstereo.io.lock: a library warning",
                        "motionstereo.io.lock: note: a library note"]
    progress = [line.removeprefix("motionstereo.progress: ") for line in told[2:]]
    assert len(progress) == 10 and progress[-1].startswith("run: 10/10 frames in ")
    assert [int(PROGRESS.match(line)["done"]) for line in progress] == list(range(1, 11))
