"""``OUT/report.html``: a run's visual report, one self-contained page.

Summary with the run's warnings first; the tracked objects' table (``tracks.csv`` as
written), their length–frequency and per-pair size distributions; a 3D viewer of every
object's fused model and of one pair's point cloud; belt speed and travel σ over time with
dropped frames marked; per-pair validity, baseline and objects; colour, height and
confidence maps of a few pairs. Everything is read from the run's files (never from the
pipeline's memory), so ``motionstereo report OUT`` makes the same page later. What a run
lacks (no models, no tracks, no clouds, a binocular run's belt motion) is said on the page.

Figures need matplotlib (the ``report`` extra): without it :func:`write_report` raises
:class:`~motionstereo.report.plots.ReportUnavailableError`, and :func:`report_after_run` (called
at the end of ``run``, ``run-binocular`` and ``models``) prints one warning line instead.
"""

from __future__ import annotations

import logging
from pathlib import Path

from motionstereo import __version__
from motionstereo.errors import InputError
from motionstereo.io.atomic import write_text_atomic
from motionstereo.io.lock import output_lock
from motionstereo.report.batch import is_batch_root, write_batch_report
from motionstereo.report.data import read_run
from motionstereo.report.html import ReportLimits, render_page
from motionstereo.report.plots import INSTALL_HINT, ReportUnavailableError, require_matplotlib

__all__ = ["INSTALL_HINT", "REPORT_NAME", "ReportLimits", "ReportUnavailableError",
           "report_after_run", "write_report"]

REPORT_NAME = "report.html"

_log = logging.getLogger(__name__)


def write_report(out_dir: str | Path, *, path: str | Path | None = None,
                 limits: ReportLimits | None = None) -> Path:
    """Write the report of a finished run.

    A batch root (``motionstereo batch --out ROOT``: ``batch.csv``, no run of its own) gets
    the batch's report (:func:`motionstereo.report.batch.write_batch_report`).

    Args:
        out_dir: the run's output folder, or a batch root.
        path: where to write it (default ``OUT/report.html``).
        limits: how many points, pairs and rows go into the page (default: a few MB for a
            1280x720 run).

    Returns:
        The report's path.

    Raises:
        ReportUnavailableError: matplotlib is not installed.
        InputError: no finished run in ``out_dir``, a damaged product, or another process
            writes into the folder (its lock names it).
    """
    require_matplotlib()
    out = Path(out_dir)
    if not out.is_dir():
        raise InputError("run folder not found", out)
    target = Path(path) if path is not None else out / REPORT_NAME

    if is_batch_root(out):  # a batch root: the batch's report (a batch running there refuses)
        with output_lock(out, command="report"):
            return write_batch_report(out, path=target)
    if limits is not None and not isinstance(limits, ReportLimits):
        raise InputError(f"limits must be a ReportLimits, got {type(limits).__name__}")
    with output_lock(out, command="report"):
        run = read_run(out)
        page = render_page(run, limits=limits or ReportLimits(), version=__version__)
        write_text_atomic(target, page)
    return target


def report_after_run(out_dir: str | Path) -> Path | None:
    """Write the report at the end of a command that finished; a failure is one warning line.

    A finished run must not fail because its report could not be made: matplotlib missing,
    a product that cannot be read, a full disk; each is one warning on the
    ``motionstereo.report`` logger (the command line shows it on stderr) and ``None``.

    Args:
        out_dir: the run's output folder.

    Returns:
        The report's path, or ``None`` when it was not written.
    """
    try:
        path = write_report(out_dir)
    except ReportUnavailableError:
        _log.warning("report skipped: matplotlib is not installed (%s)", INSTALL_HINT)
        return None
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # the run itself finished: say why, go on
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        _log.warning("report not written: %s: %s", type(exc).__name__, reason)
        return None
    _log.info("report -> %s", path)
    return path
