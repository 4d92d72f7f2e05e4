"""`dronepaint`: the ground station's command line.

Each subcommand lives in its own module `gcs_plugin/cli/<name>_cmd.py` exposing
`register(subparsers)`, which adds its parser and sets `func(args) -> int` on it.
Exit codes: 0 success, 1 a run failed (e.g. a vehicle), 2 bad input (message on stderr).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from gcs_plugin.errors import DRONEPAINT_ERRORS

SUBCOMMANDS = ("plan", "sim", "fly", "gesture", "run", "demo", "eval", "replay")
MAVSDK_COMMANDS = frozenset({"fly", "run", "demo", "replay"})

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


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
    args = parser.parse_args(argv)
    if args.command in MAVSDK_COMMANDS:
        from gcs_plugin.links.mavsdk_bridge import route_mavsdk_log

        route_mavsdk_log("WARN")  # MAVSDK's own lines go to Python logging, not stdout
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("dronepaint: interrupted", file=sys.stderr)
        return 130
    except DRONEPAINT_ERRORS as exc:
        print(f"dronepaint {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT if _is_bad_input(exc) else EXIT_FAILED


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
