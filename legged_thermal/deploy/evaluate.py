"""The controller end to end on the emulated A1, measured by the robot's ground truth.

- ``endurance``: lock-step (deterministic), the endurance scenario of :mod:`legged_thermal.eval.sim2sim`
  (3 kg, 1 m/s, 25 C ambient, 35 C start, Menagerie's model, seed 0), one robot, from lying on the ground
  through the stand-up to ``--minutes`` of policy; the statistics are the endurance evaluation's own
  (:class:`~legged_thermal.scenario.tally.Tally`, from the policy's start), so they compare key by key with
  ``python -m legged_thermal.eval.sim2sim --num-envs 1``.
- ``realtime``: the same in real time for ``--seconds``, with the network's latency, jitter and losses;
  the result adds the loop's timing (median, p99 and maximum of the period).

    python -m legged_thermal.deploy.evaluate endurance --policy a1_thermal --minutes 30 --json
    python -m legged_thermal.deploy.evaluate realtime --policy a1_thermal --seconds 60 --latency-ms 20 \\
        --loss 0.05 --json

The last line of ``--json`` output is one JSON object: the tally's result, ``deploy`` (how the controller's
run ended, its timing), ``emulator`` (its settings) and ``run_info``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

MODES = ("endurance", "realtime")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from legged_thermal.cli import POLICY_HELP, ArgumentParser, non_negative_float, positive_float

    p = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mode", choices=MODES)
    p.add_argument("--policy", help=POLICY_HELP)
    p.add_argument("--minutes", type=positive_float, default=30.0, help="endurance: policy minutes (30)")
    p.add_argument("--seconds", type=positive_float, default=60.0, help="realtime: policy seconds (60)")
    p.add_argument("--latency-ms", type=non_negative_float, default=0.0, help="one-way packet delay [ms]")
    p.add_argument("--jitter-ms", type=non_negative_float, default=0.0, help="further uniform delay [ms]")
    p.add_argument("--loss", type=non_negative_float, default=0.0, help="probability a packet is lost")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a DeployConfig setting")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line, last")
    return p.parse_args(argv)


def evaluate(args: argparse.Namespace) -> dict[str, Any]:
    """Run the controller on the emulated robot as ``args`` says; the result (see the module docstring)."""
    import numpy as np

    from legged_thermal.cli import policy_path
    from legged_thermal.config import build, to_dict
    from legged_thermal.deploy.config import DeployConfig
    from legged_thermal.deploy.safety import END, OVERHEAT
    from legged_thermal.deploy.session import connect_emulator, run_policy
    from legged_thermal.learning.export import read_policy_spec
    from legged_thermal.provenance import run_info

    lockstep = args.mode == "endurance"
    emulator = {
        "lockstep": lockstep,
        "latency_ms": args.latency_ms,
        "jitter_ms": args.jitter_ms,
        "loss": args.loss,
    }
    overrides = [f"emulator.{key}={json.dumps(value)}" for key, value in emulator.items()]
    config = build(DeployConfig, [], [*args.set, *overrides])
    source = policy_path(args.policy)
    spec = read_policy_spec(source)[1]
    seconds = args.minutes * 60.0 if lockstep else args.seconds
    connection = connect_emulator(config, spec, minutes=seconds / 60.0)
    robot = connection.robot

    def on_phase(phase: str) -> None:
        if phase == "policy":
            with robot.lock:
                robot.start_tally(float(spec["t_max_C"]))

    wall = time.monotonic()
    try:
        report = run_policy(
            connection,
            source,
            config,
            command=np.array(robot.scenario.command),
            seconds=seconds,
            on_phase=on_phase,
        )
        with robot.lock:
            if report.reason != END:
                robot.stop_tally(tripped=report.reason == OVERHEAT)
            result = robot.summary()
    finally:
        connection.close()
    result["wall_s"] = round(time.monotonic() - wall, 1)
    result["policy"] = str(source)
    result["deploy"] = {
        "mode": args.mode,
        "reason": report.reason,
        "phase": report.phase,
        "policy_periods": report.policy_periods,
        "lowlevel_hz": config.lowlevel_hz,
        **report.timing(),
        "emulator_behind_max_ms": None if lockstep else round(robot.behind_s * 1e3, 3),
    }
    result["emulator"] = to_dict(config.emulator)
    result["run_info"] = run_info("cpu", config.emulator.seed, machine=f"{os.cpu_count()}-core CPU")
    return result


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from legged_thermal.interrupts import interrupt_on_sigterm

    interrupt_on_sigterm()
    result = evaluate(args)
    deploy = result["deploy"]
    print(
        f"{deploy['mode']}: {result['walking_minutes_mean']} min of policy, ended by {deploy['reason']}; "
        f"falls {result['falls']}, minutes to protection {result['minutes_to_protection']}, hottest "
        f"{result['hottest_motor']} {max(result['max_temperature_C'].values())} C, "
        f"v_x {result['vx_mean']} m/s; "
        f"period median {deploy['period_median_ms']} ms, p99 {deploy['period_p99_ms']} ms"
    )
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    from legged_thermal.cli import run_main

    raise SystemExit(run_main(main))
