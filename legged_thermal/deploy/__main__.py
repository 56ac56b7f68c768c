"""Run an exported policy on a Unitree A1, or on the emulated A1, from its policy files alone.

    python -m legged_thermal.deploy --policy a1_thermal --robot a1 --command 0.5 0 0
    python -m legged_thermal.deploy --policy a1_thermal --robot sim --seconds 60 --latency-ms 20 --loss 0.05

The controller reads the robot's low-level state, builds the observation from ``policy.json`` (its layout,
scales, history order and joint order, mapped to the robot's), runs ``policy.pt`` (or ``policy.onnx``
with ``--runtime onnx``) every control period (50 Hz), and sends joint targets with ``policy.json``'s kp
and kd at the low-level rate (500 Hz). Before the policy starts it stands the robot up from where it lies;
it goes to damping mode on a stalled policy or state, a fall, a motor near T_max, a joint too fast or past
its range, too much motor power, Ctrl-C and at the end. Gains the SDK's wire cannot carry are refused; the
command is held to the policy's trained ranges. With ``--governor`` the thermal governor scales the
command so that no motor reaches the overheat threshold, and lies the robot down to cool when slowing is
not enough (docs/DEPLOY.md). ``--robot a1`` needs the SDK's Python wrapper ``robot_interface``
(``scripts/build_a1_sdk.sh``, docs/DEPLOY.md).
The run is logged to MCAP with play.py's channels (``--mcap``). Settings: ``--config FILE.toml`` and
``--set safety.max_tilt_deg=45`` (legged_thermal/deploy/config.py).
"""

from __future__ import annotations

import argparse
import datetime
import json
from pathlib import Path

ROBOTS = ("a1", "sim")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from legged_thermal.cli import (
        POLICY_HELP,
        ArgumentParser,
        add_governor_arguments,
        finite_float,
        non_negative_float,
        positive_float,
    )
    from legged_thermal.deploy.commands import SOURCES
    from legged_thermal.deploy.inference import RUNTIMES

    p = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", help=POLICY_HELP + "; or the folder of policy.pt")
    p.add_argument("--robot", choices=ROBOTS, default="a1", help="a1 (the SDK) or sim (the emulator)")
    p.add_argument("--runtime", choices=RUNTIMES, default="torch", help="policy.pt (torch) or policy.onnx")
    p.add_argument(
        "--command",
        nargs=3,
        type=finite_float,
        metavar=("VX", "VY", "YAW"),
        default=(0.0, 0.0, 0.0),
        help="v_x, v_y [m/s], yaw rate [rad/s]: the fixed command, or the start of the keyboard's",
    )
    p.add_argument("--command-source", choices=SOURCES, default="fixed", help="fixed, keyboard or gamepad")
    p.add_argument("--seconds", type=positive_float, help="policy time, then damping (default: until Ctrl-C)")
    p.add_argument("--lockstep", action="store_true", help="sim: simulated time moves with the controller")
    p.add_argument("--latency-ms", type=non_negative_float, help="sim: one-way delay of every packet [ms]")
    p.add_argument("--jitter-ms", type=non_negative_float, help="sim: further uniform delay [ms]")
    p.add_argument("--loss", type=non_negative_float, help="sim: probability a packet is lost")
    p.add_argument("--config", type=Path, help="TOML file of DeployConfig settings")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a DeployConfig setting")
    p.add_argument("--mcap", type=Path, help="log file (default logs/deploy/<policy>_<robot>_<time>.mcap)")
    p.add_argument("--json", action="store_true", help="print the run's report as one JSON line, last")
    add_governor_arguments(p)
    return p.parse_args(argv)


def build_config(args: argparse.Namespace):
    """The :class:`~legged_thermal.deploy.config.DeployConfig` of the file, the ``--set`` and the flags."""
    from legged_thermal.config import build
    from legged_thermal.deploy.config import DeployConfig

    flags = {
        "lockstep": "true" if args.lockstep else None,
        "latency_ms": args.latency_ms,
        "jitter_ms": args.jitter_ms,
        "loss": args.loss,
    }
    overrides = [f"emulator.{key}={value}" for key, value in flags.items() if value is not None]
    return build(DeployConfig, [args.config] if args.config else [], [*args.set, *overrides])


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import numpy as np

    from legged_thermal.cli import policy_path
    from legged_thermal.deploy.session import connect_a1, connect_emulator, run_policy
    from legged_thermal.interrupts import interrupt_on_sigterm
    from legged_thermal.learning.export import read_policy_spec
    from legged_thermal.thermal.governor import governor_config

    config = build_config(args)
    source = policy_path(args.policy)
    governor = None
    if (governor_cfg := governor_config(args)) is not None:
        from legged_thermal.deploy.governing import robot_governor

        governor = robot_governor(source, config.safety, governor_cfg)
    interrupt_on_sigterm()
    if args.robot == "a1":
        connection = connect_a1(config)
    else:
        try:
            raw_spec = read_policy_spec(source)[1]
        except Exception:  # the run below reports it, after damping the emulated robot
            raw_spec = {}
        connection = connect_emulator(config, raw_spec)
    stamp = datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    name = source.parent.name if source.suffix == ".pt" else source.name
    mcap = args.mcap or Path("logs/deploy") / f"{name}_{args.robot}_{stamp}.mcap"
    try:
        report = run_policy(
            connection,
            source,
            config,
            command=np.array(args.command),
            command_source=args.command_source,
            runtime=args.runtime,
            seconds=args.seconds,
            mcap=mcap,
            governor=governor,
        )
    finally:
        connection.close()
    result = {
        "reason": report.reason,
        "phase": report.phase,
        "policy_periods": report.policy_periods,
        "rest_periods": report.rest_periods,
        "rests": report.rests,
        **report.timing(),
        "mcap": str(mcap),
    }
    print(
        f"ended in {report.phase} ({report.reason}) after {report.policy_periods} policy periods; "
        f"robot in damping mode; log {mcap}"
    )
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    from legged_thermal.cli import run_main

    raise SystemExit(run_main(main))
