"""`dronepaint`: the ground station's command line.

Each subcommand lives in its own module `gcs_plugin/cli/<name>_cmd.py` exposing
`register(subparsers)`, which adds its parser and sets `func(args) -> int` on it.
Exit codes: 0 success, 1 a run failed (e.g. a vehicle), 2 bad input (message on stderr).

`main(argv)` returns the exit code for every outcome, argparse's own refusals included (a
range-checked option, `gcs_plugin.cli.arg_types`, an unknown option, `--help`), so callers and
tests never see SystemExit. The mapping of errors to codes, in one place (`exit_code`):

- 2, bad input: UsageError, every mission PlanError (drawing, files, safety, infeasible), the
  gesture package's SourceError / LandmarkError / ConfigError, SimConfigError, and an OSError
  naming a path that cannot be used (missing, not permitted, a directory) — "dronepaint plan: error:
  d.json: strokes[0].t_s[1]: expected a number, got 'a'";
- 1, a run failed: every other project error (a vehicle link, the swarm, a model file);
- 130: interrupted (Ctrl-C).

Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import sys
from collections.abc import Sequence

from gcs_plugin.errors import DRONEPAINT_ERRORS

SUBCOMMANDS = ("plan", "sim", "fly", "gesture", "run", "demo", "eval", "replay", "rtk")
MAVSDK_COMMANDS = frozenset({"fly", "run", "demo", "replay"})

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
#: OSErrors that mean the user named a path that cannot be used (exit 2); others (a full
#: disk, an I/O error) are a failed run (exit 1).
_BAD_PATH = (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError,
             FileExistsError)
_BAD_PATH_ERRNO = frozenset({errno.ENAMETOOLONG, errno.EROFS, errno.ELOOP})


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dronepaint",
        description="Paint with light in the sky: hand gestures -> drone-swarm flights.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMANDS:
        importlib.import_module(f"gcs_plugin.cli.{name}_cmd").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: usage error (2) or --help (0), message printed
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    if args.command in MAVSDK_COMMANDS:
        from gcs_plugin.links.mavsdk_bridge import route_mavsdk_log

        route_mavsdk_log("WARN")  # MAVSDK's own lines go to Python logging, not stdout
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("dronepaint: interrupted", file=sys.stderr)
        return 130
    except (*DRONEPAINT_ERRORS, OSError) as exc:
        code = exit_code(exc)
        if code is None:
            raise
        print(f"dronepaint {args.command}: error: {_describe(exc)}", file=sys.stderr)
        return code


def exit_code(exc: BaseException) -> int | None:
    """The exit code for `exc` (module docstring), None for an exception that is a bug."""
    if isinstance(exc, OSError):
        if exc.filename is None:
            return None
        return EXIT_BAD_INPUT if isinstance(exc, _BAD_PATH) or exc.errno in _BAD_PATH_ERRNO \
            else EXIT_FAILED
    if isinstance(exc, DRONEPAINT_ERRORS):
        return EXIT_BAD_INPUT if _is_bad_input(exc) else EXIT_FAILED
    return None


def _describe(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror or exc}"
    return str(exc)


def _is_bad_input(exc: BaseException) -> bool:
    from gcs_plugin.errors import UsageError
    from gesture.errors import ConfigError, LandmarkError, SourceError
    from mission.errors import DrawingError, MissionFileError, PlanError, SafetyError
    from sim_harness.errors import SimConfigError

    if isinstance(exc, SafetyError):
        return True
    bad = (UsageError, DrawingError, MissionFileError, PlanError, SimConfigError, ConfigError,
           LandmarkError, SourceError)
    return isinstance(exc, bad)


if __name__ == "__main__":
    sys.exit(main())
