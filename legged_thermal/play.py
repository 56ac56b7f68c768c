"""The replay job behind ``play.py``: a policy walks headless, telemetry goes to MCAP, plots beside it."""

from __future__ import annotations

import argparse
import datetime
import json
from pathlib import Path

from legged_thermal.eval.endurance import Scenario, policy_path


def main(args: argparse.Namespace) -> int:
    """Play the policy of ``args``; returns the exit code."""
    from legged_thermal.interrupts import interrupt_on_sigterm

    interrupt_on_sigterm()
    from legged_thermal.eval.endurance import run
    from legged_thermal.eval.plots import make_plots
    from legged_thermal.eval.policy import load_checkpoint_for_eval, load_policy_for_eval, open_telemetry
    from legged_thermal.train import default_device

    device = "cpu" if args.backend == "mujoco" else (args.device or default_device())
    backend = args.backend or ("mujoco" if device.startswith("cpu") else "newton")
    num_envs = args.num_envs
    scenario = Scenario(
        minutes=args.seconds / 60.0,
        payload=args.payload,
        command=args.command,
        ambient=args.ambient,
        init_temp=args.init_temp,
        num_envs=num_envs,
        seed=args.seed,
        warmup_s=min(3.0, args.seconds / 4.0),
    )
    if args.checkpoint:
        source = Path(args.checkpoint)
        env, policy, spec = load_checkpoint_for_eval(source, args.task, scenario, device, backend=backend)
    else:
        source = policy_path(args.policy)
        if not args.policy and not source.is_file():
            print(
                f"play.py: no shipped policy ({source} is missing). Train one with\n"
                "  python train.py --task a1_thermal\n"
                "then play it with\n"
                "  python play.py --policy logs/a1_thermal/<run>/exported/policy.pt"
            )
            return 1
        env, policy, spec = load_policy_for_eval(source, scenario, device, backend=backend)
    stamp = datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    mcap = (
        Path(args.mcap) if args.mcap else Path("logs/play") / f"{source.parent.name}_{backend}_{stamp}.mcap"
    )
    print(
        f"playing {source} ({backend}, {device}, {num_envs} env(s)) for {args.seconds:g} s: "
        f"command {args.command}, payload {args.payload:g} kg, ambient {args.ambient:g} C"
    )
    with open_telemetry(mcap, env) as telemetry:
        result = run(
            env, policy, scenario, t_protect=float(spec["t_max_C"]), telemetry=telemetry, progress=False
        )
    print(f"telemetry: {mcap} (open it in Foxglove)")
    plots = make_plots([mcap], mcap.with_suffix(""))
    for path in plots:
        print(f"plot: {path}")
    print(
        json.dumps(
            {k: result[k] for k in ("vx_mean", "vx_error_mean", "max_temperature_C", "falls", "tripped")}
        )
    )
    return 0
