"""Replay a policy headless and record MCAP telemetry: ``python play.py`` plays the shipped policy.

With no arguments: the shipped thermal-aware policy (resources/policies/a1_thermal/) walks for 60 s of
simulated time at 1 m/s with a 3 kg payload; the MCAP file and the plots (the paper's figures 5-9;
``--no-plots``: none) are written under logs/play/ (open the MCAP in Foxglove with
resources/foxglove/a1_thermal_layout.json). On a terminal a progress bar shows the simulated time, the
speed and the hottest motor (``--quiet``: none). ``--live`` also serves the telemetry to the Foxglove app
while the policy walks; ``--video out.mp4`` films the run. Arguments are parsed before anything heavy is
imported. The work is done by :func:`legged_thermal.play.main`.
"""

from __future__ import annotations

import argparse
import math
import sys

from legged_thermal.cli import (
    POLICY_HELP,
    ArgumentParser,
    add_governor_arguments,
    device_name,
    finite_float,
    non_negative_float,
    positive_float,
    positive_int,
    run_main,
)
from legged_thermal.envs.tasks import TASKS
from legged_thermal.progress import add_quiet_argument
from legged_thermal.scenario.config import TERRAINS
from legged_thermal.sim import BACKENDS


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--policy", help=POLICY_HELP)
    source.add_argument("--checkpoint", help="training checkpoint model_*.pt (needs --task)")
    parser.add_argument("--task", help=f"task of --checkpoint: {', '.join(TASKS.names())}")
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        help="newton (batched, Warp) or mujoco (plain MuJoCo, CPU: sim-to-sim); default mujoco on the "
        "CPU, newton otherwise",
    )
    parser.add_argument("--num-envs", type=positive_int, default=1, help="envs to simulate (default 1)")
    parser.add_argument("--device", type=device_name, help="cuda or cpu (default: cuda when present)")
    parser.add_argument(
        "--seconds", type=positive_float, default=60.0, help="simulated time [s] (default 60)"
    )
    parser.add_argument("--command", default="1.0,0.0,0.0", help="vx,vy,yaw_rate [m/s, m/s, rad/s]")
    parser.add_argument(
        "--payload", type=non_negative_float, default=3.0, help="payload on the back [kg] (default 3)"
    )
    parser.add_argument(
        "--ambient", type=finite_float, default=25.0, help="ambient temperature [C] (default 25)"
    )
    parser.add_argument("--init-temp", type=finite_float, default=35.0, help="initial motor temperature [C]")
    parser.add_argument("--mcap", help="MCAP output file (default logs/play/<policy>_<time>.mcap)")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument(
        "--terrain",
        choices=TERRAINS,
        default="flat",
        help="flat (default) or rough: the training heightfield, periodic, robots moved back at its edge",
    )
    parser.add_argument(
        "--live",
        nargs="?",
        const="127.0.0.1:8765",
        metavar="HOST:PORT",
        help="also serve the telemetry on Foxglove's WebSocket protocol while the policy walks, at real "
        "speed (default 127.0.0.1:8765; in the Foxglove app: Open connection, Foxglove WebSocket)",
    )
    parser.add_argument(
        "--video",
        metavar="OUT.mp4",
        help="render env 0 into an mp4 file, each motor's link coloured by its temperature (needs an "
        "OpenGL context for MuJoCo, e.g. MUJOCO_GL=egl, and pip install -e '.[video]')",
    )
    parser.add_argument(
        "--no-plots", action="store_true", help="skip the figures written after the run (a few seconds)"
    )
    add_governor_arguments(parser)
    add_quiet_argument(parser)
    args = parser.parse_args(argv)
    if args.checkpoint and not args.task:
        parser.error("--checkpoint needs --task (the task the checkpoint was trained on)")
    if args.task and args.task not in TASKS:
        parser.error(TASKS.unknown_message(args.task))
    try:
        command = tuple(float(v) for v in args.command.split(","))
        if len(command) != 3 or not all(map(math.isfinite, command)):
            raise ValueError
    except ValueError:
        parser.error(f"--command {args.command!r}: expected three finite numbers vx,vy,yaw_rate")
    args.command = command
    if args.live is not None:
        host, _, port = args.live.rpartition(":")
        if not host or not port.isdigit() or int(port) > 65535:
            parser.error(f"--live {args.live!r}: expected HOST:PORT, e.g. 127.0.0.1:8765")
        args.live = (host, int(port))
    if args.video is not None and not args.video.endswith(".mp4"):
        parser.error(f"--video {args.video!r}: expected a file name ending in .mp4")
    return args


if __name__ == "__main__":
    arguments = parse_args()
    from legged_thermal.play import main

    sys.exit(run_main(lambda: main(arguments)))
