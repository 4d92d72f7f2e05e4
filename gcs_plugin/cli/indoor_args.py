"""Command-line options shared by every command that flies Crazyflies indoors (`fly`, `run`)."""

from __future__ import annotations

import argparse


def add_indoor_arguments(p: argparse.ArgumentParser) -> None:
    """--mocap, --mocap-bodies, --mocap-lost and --box, as `crazyflie_fly.options_from_args` reads
    them."""
    p.add_argument("--mocap", metavar="SPEC",
                   help="Crazyflie: motion capture vicon:HOST | qualisys:HOST | optitrack:HOST | "
                        "vrpn:HOST | mock[:BODIES]; a lost body lands its drone")
    p.add_argument("--mocap-bodies", metavar="NAME[,NAME...]",
                   help="Crazyflie: rigid-body name per URI (default cf1,cf2,...)")
    p.add_argument("--mocap-lost", choices=("land", "hold", "emergency_stop", "none"),
                   default="land", help="Crazyflie: what a drone does when its body is lost")
    p.add_argument("--box", metavar="XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX",
                   help="Crazyflie: indoor flight box in metres (default -2,-2,0,2,2,2.5)")
