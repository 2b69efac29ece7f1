"""The ``motionstereo`` command line: a thin dispatcher over the stage modules.

Each sub-command lives in the module of its stage, which exposes ``add_arguments(parser)`` and
``run(args) -> int``. Modules are imported only when their command runs, so start-up stays fast.

``-q/--quiet``, ``-v/--verbose`` and ``--log-file`` (:mod:`motionstereo.log`) are accepted
before the sub-command and after it.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

from motionstereo import __version__
from motionstereo.errors import InputError, describe_os_error, missing_extra
from motionstereo.log import configure_logging, end_progress_line, log_to_file, reset_logging

#: sub-command -> (module implementing it, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "synth": ("motionstereo.synth.cli", "render a synthetic conveyor clip with exact ground truth"),
    "match": ("motionstereo.stereo.cli", "dense disparity for one rectified stereo pair"),
    "calibrate-camera": ("motionstereo.camera.cli_camera", "camera intrinsics from a board"),
    "calibrate-belt": ("motionstereo.belt.cli", "belt homography, scale and distance"),
    "calibrate-rig": ("motionstereo.camera.cli_rig", "binocular rig calibration"),
    "belt-motion": ("motionstereo.motion.cli", "belt travel per frame, timing recovery"),
    "run": ("motionstereo.pipeline.cli", "motion-stereo reconstruction of a clip"),
    "run-binocular": ("motionstereo.pipeline.cli_binocular", "binocular reconstruction"),
    "models": ("motionstereo.reconstruct.cli", "fused 3D model, measurements and new views "
               "per object of a run"),
    "evaluate": ("motionstereo.evaluate.cli", "score a reconstruction against ground truth"),
    "export": ("motionstereo.export.cli", "a run's detections and objects for other tools "
               "(VIAME/DIVE CSV, COCO, per-object PLY)"),
    "report": ("motionstereo.report.cli", "OUT/report.html: a run's figures, tables and 3D view"),
    "batch": ("motionstereo.batch.cli", "many clips into one root, locally or on Dask; resumable"),
}


def _log_file(text: str) -> Path:
    """``--log-file``: a file in a folder that exists."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a folder, not a file")
    folder = path.parent
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"the folder {folder} does not exist")
    return path


def _add_output_options(parser: argparse.ArgumentParser, *, prefix: str = "",
                        default: object = None) -> None:
    """``-q``, ``-v``, ``--log-file``; the sub-commands' copies store under ``prefix``."""
    quiet = parser.add_mutually_exclusive_group()
    quiet.add_argument("-q", "--quiet", dest=f"{prefix}quiet", action="store_true",
                       default=False if default is None else default,
                       help="warnings and errors only, no progress")
    quiet.add_argument("-v", "--verbose", dest=f"{prefix}verbose", action="count",
                       default=0 if default is None else default,
                       help="debug lines too (repeatable)")
    parser.add_argument("--log-file", dest=f"{prefix}log_file", type=_log_file, metavar="PATH",
                       default=default, help="append everything at INFO (DEBUG with -v), "
                       "progress included, with timestamps to PATH")


def build_parser(only: str | None = None, *, lazy: bool = False) -> argparse.ArgumentParser:
    """Build the argument parser.

    Every sub-command is listed with its one-line help from :data:`COMMANDS`; its module
    (its own arguments) is imported only where needed.

    Args:
        only: import just this sub-command's module.
        lazy: with ``only`` None, import no sub-command's module (``motionstereo --help``
            and a bare ``motionstereo`` then load no OpenCV, numba or Open3D); without it
            every module is imported (the whole parser, e.g. for tests of every option).
    """
    parser = argparse.ArgumentParser(prog="motionstereo", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"motionstereo {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an error")
    _add_output_options(parser)
    # the same options after the sub-command; SUPPRESS: absent ones leave no attribute
    common = argparse.ArgumentParser(add_help=False)
    _add_output_options(common, prefix="sub_", default=argparse.SUPPRESS)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        cmd = sub.add_parser(name, help=help_text, description=help_text, parents=[common])
        if name == only or (only is None and not lazy):
            module = _load(module_name)
            if module is not None:
                module.add_arguments(cmd)
                cmd.set_defaults(_module=module)
            else:  # take its arguments as they are, so main can say what is missing
                cmd.add_argument("_arguments", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    return parser


#: sub-command module -> why it cannot be loaded here (an optional package is missing)
_UNAVAILABLE: dict[str, str] = {}


def _load(module_name: str) -> ModuleType | None:
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        advice = missing_extra(exc)
        if advice is not None:
            _UNAVAILABLE[module_name] = advice
            return None
        if exc.name and module_name.startswith(exc.name):
            return None
        raise


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    argv = _join_negative_ranges(list(sys.argv[1:] if argv is None else argv))
    only = next((a for i, a in enumerate(argv) if a in COMMANDS
                 and (i == 0 or argv[i - 1] != "--log-file")), None)
    parser = build_parser(only, lazy=True)
    args = parser.parse_args(argv)
    _merge_output_options(parser, args)
    if args.command is None:
        parser.print_help()
        return 2
    module = getattr(args, "_module", None)
    if module is None:
        why = _UNAVAILABLE.get(COMMANDS[args.command][0], "not available in this build")
        print(f"motionstereo {args.command}: error: {why}", file=sys.stderr)
        return 2
    try:
        configure_logging(verbosity=-1 if args.quiet else args.verbose, log_file=args.log_file)
    except OSError as exc:
        print(f"motionstereo {args.command}: error: --log-file: {describe_os_error(exc)}",
              file=sys.stderr)
        return 1
    try:
        log_to_file(logging.INFO, f"motionstereo {__version__}: motionstereo {shlex.join(argv)}")
        return int(module.run(args) or 0)
    except InputError as exc:
        _error(f"motionstereo {args.command}: error: {exc}")
        return 1
    except KeyboardInterrupt:
        _error("interrupted")
        return 130
    except (OSError, MemoryError) as exc:
        # ordinary conditions of the machine (a folder that cannot be written, a full disk,
        # a file that vanished, too little memory): one line naming the path, not a traceback
        if getattr(args, "debug", False):
            end_progress_line()
            log_to_file(logging.ERROR, f"motionstereo {args.command}: error", exc_info=True)
            raise
        _error(f"motionstereo {args.command}: error: {describe_os_error(exc)}")
        return 1
    except ImportError as exc:
        # a stage that needs an optional package this install lacks (an extra not installed)
        advice = missing_extra(exc)
        if advice is None or getattr(args, "debug", False):
            end_progress_line()
            log_to_file(logging.ERROR, f"motionstereo {args.command}: error", exc_info=True)
            raise
        _error(f"motionstereo {args.command}: error: {advice}")
        return 1
    except Exception:
        end_progress_line()
        log_to_file(logging.ERROR, f"motionstereo {args.command}: error", exc_info=True)
        raise
    finally:
        reset_logging()


def _merge_output_options(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Fold the output options given after the sub-command into ``args.quiet``,
    ``args.verbose`` and ``args.log_file``."""
    if hasattr(args, "sub_quiet"):
        args.quiet = args.quiet or args.sub_quiet
    args.verbose += getattr(args, "sub_verbose", 0)
    if getattr(args, "sub_log_file", None) is not None:
        if args.log_file is not None and args.log_file != args.sub_log_file:
            parser.error("--log-file given twice")
        args.log_file = args.sub_log_file
    if args.quiet and args.verbose:
        parser.error("argument -v/--verbose: not allowed with argument -q/--quiet")
    for name in ("sub_quiet", "sub_verbose", "sub_log_file"):
        if hasattr(args, name):
            delattr(args, name)


def _error(line: str) -> None:
    """The command's one error line: on stderr as it always was, and in the log file."""
    end_progress_line()
    print(line, file=sys.stderr)
    log_to_file(logging.ERROR, line)


#: options whose value may start with a minus sign that argparse would take for an option
_RANGE_OPTIONS = ("--disparities",)


def _join_negative_ranges(argv: list[str]) -> list[str]:
    """``--disparities -32:64`` as ``--disparities=-32:64`` (argparse takes ``-32:64``, which
    is no plain negative number, for an option)."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        token = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else ""
        if token in _RANGE_OPTIONS and nxt[:1] == "-" and nxt[1:2].isdigit():
            out.append(f"{token}={nxt}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out
