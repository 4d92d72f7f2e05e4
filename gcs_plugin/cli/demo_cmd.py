"""`dronepaint demo [--vehicles N] [--out DIR]`: the whole system, no hardware, no camera.

A virtual operator (synthesized hands) takes off, traces a square, a circle and a triangle, erases
a slip, confirms and lands; the real classifier, recognizer, session, planner and MAVSDK links fly
it on an in-process simulated fleet. Writes DIR/report.json, DIR/report.png and the session
journal, and prints the paper's Table-1 figures per shape.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from pathlib import Path

from gcs_plugin.cli.arg_types import PORT_MAX, SEED, float_in, int_in
from gcs_plugin.errors import UsageError
from mission.evaluation import SHAPES


def shape_list(text: str) -> tuple[str, ...]:
    """argparse type of --shapes: 1..3 distinct names of `mission.evaluation.SHAPES`."""
    names = tuple(s.strip() for s in text.split(","))
    bad = [s for s in names if s not in SHAPES]
    if bad or not names or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of distinct shapes from {','.join(SHAPES)}")
    return names


def register(subparsers) -> None:
    p = subparsers.add_parser("demo", help="run the end-to-end demo on simulated drones",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--vehicles", type=int_in(1, 50), default=3, metavar="N",
                   help="simulated vehicles (default 3)")
    p.add_argument("--out", type=Path, default=Path("out/demo"), metavar="DIR",
                   help="output folder (default out/demo)")
    p.add_argument("--shapes", type=shape_list, default=SHAPES,
                   help="comma-separated targets to trace (default square,circle,triangle)")
    p.add_argument("--speed", type=float_in(0, 5, unit="m/s", lo_open=True),
                   default=1.0, metavar="M_S",
                   help="painting speed (default 1 m/s)")
    p.add_argument("--no-slip", action="store_true", help="do not draw and erase a slip")
    p.add_argument("--seed", type=SEED, default=7, help="seed of the virtual operator")
    p.add_argument("--console-port", type=int_in(0, PORT_MAX), metavar="P",
                   help="watch it in the web console on 127.0.0.1:P (0: any free port); open "
                        "the URL printed on stderr, with its token, once")
    p.set_defaults(func=run)


def run(args) -> int:
    from rich.console import Console
    from rich.table import Table

    from gcs_plugin.demo.config import DemoConfig
    from gcs_plugin.demo.report import table_rows
    from gcs_plugin.demo.show import run_demo

    if args.console_port is not None and not 0 <= args.console_port < 65536:
        raise UsageError(f"--console-port must be 0..65535, got {args.console_port}")
    cfg = DemoConfig(vehicles=args.vehicles, shapes=tuple(args.shapes), speed_m_s=args.speed,
                     slip=not args.no_slip, seed=args.seed, console_port=args.console_port)
    err = Console(stderr=True)
    t0 = time.monotonic()

    def log(msg: str) -> None:
        err.print(f"[dim]{time.monotonic() - t0:6.1f} s[/dim] {msg}")

    result = asyncio.run(run_demo(cfg, args.out, log))
    rep = result.report
    table = Table(title=f"DronePaint demo: {cfg.vehicles} vehicle(s), offboard at "
                        f"{cfg.speed_m_s:g} m/s\ndrawn vs target | flown vs processed "
                        "(cm; time s)")
    for col in ("shape", "max", "mean", "RMSE", "time", "max", "mean", "RMSE", "time"):
        table.add_column(col, justify="right", no_wrap=True)
    for row in table_rows(rep):
        table.add_row(*row)
    Console(file=sys.stdout).print(table)
    print(f"report: {args.out / 'report.json'}, {args.out / 'report.png'}; "
          f"journal: {args.out / 'session.jsonl'}; {rep['wall_time_s']:.0f} s")
    print(json.dumps({"shapes": {k: {"drawn_mean_cm": v["drawn_vs_target"]["mean_cm"],
                                     "flown_mean_cm": (v["flown_vs_processed"] or {}).get(
                                         "mean_cm")}
                                 for k, v in rep["shapes"].items()},
                      "wall_time_s": rep["wall_time_s"]}))
    return 0
