"""The replay job behind ``play.py``: a policy walks headless, telemetry goes to MCAP (and to the Foxglove
app with ``--live``), plots beside it, a video with ``--video``."""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from legged_thermal.cli import policy_path
from legged_thermal.scenario.config import Scenario
from legged_thermal.sim import default_backend


class _StepLoggers:
    """Hands every logged step to several loggers: the MCAP telemetry and the video."""

    def __init__(self, loggers: Sequence[Any]) -> None:
        self.loggers = loggers

    def log_step(self, t_s: float, snapshot: Mapping[str, Any]) -> None:
        for logger in self.loggers:
            logger.log_step(t_s, snapshot)


def main(args: argparse.Namespace) -> int:
    """Play the policy of ``args``; returns the exit code."""
    from legged_thermal.interrupts import interrupt_on_sigterm
    from legged_thermal.thermal.governor import governor_config

    governor = governor_config(args)
    interrupt_on_sigterm()
    if args.video:  # before anything imports mujoco, which reads MUJOCO_GL at import
        from legged_thermal.eval.video import VideoUnavailableError, check_available, prefer_headless_gl

        prefer_headless_gl()
        try:
            check_available()
        except VideoUnavailableError as error:
            print(f"play.py: {error}", file=sys.stderr)
            return 2
    from legged_thermal.device import default_device
    from legged_thermal.eval.scenario import (
        load_checkpoint_for_eval,
        load_policy_for_eval,
        open_telemetry,
        run,
    )
    from legged_thermal.progress import SimProgress
    from legged_thermal.provenance import run_info
    from legged_thermal.resources import resource_path

    device = "cpu" if args.backend == "mujoco" else (args.device or default_device())
    backend = args.backend or default_backend(device)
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
        backend=backend,
        terrain=args.terrain,
        governor=governor,
    )
    if args.checkpoint:
        source = Path(args.checkpoint)
        env, policy, spec = load_checkpoint_for_eval(source, args.task, scenario, device)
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
        env, policy, spec = load_policy_for_eval(source, scenario, device)
    stamp = datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    mcap = (
        Path(args.mcap) if args.mcap else Path("logs/play") / f"{source.parent.name}_{backend}_{stamp}.mcap"
    )
    print(
        f"playing {source} ({backend}, {device}, {num_envs} env(s)) for {args.seconds:g} s: "
        f"command {args.command}, payload {args.payload:g} kg, ambient {args.ambient:g} C"
    )
    with contextlib.ExitStack() as stack:
        live = None
        if args.live:
            from legged_thermal.telemetry.live import LiveServer

            host, port = args.live
            try:
                live = stack.enter_context(LiveServer(host=host, port=port))
            except OSError as error:
                print(f"play.py: --live: {error}", file=sys.stderr)
                return 2
            print(f"live view: {live.url} (Foxglove: Open connection, Foxglove WebSocket)", flush=True)
        telemetry = open_telemetry(mcap, env, live=live, governor=governor is not None)
        loggers = [stack.enter_context(telemetry)]
        if args.video:
            from legged_thermal.eval.video import VideoRecorder
            from legged_thermal.sim.robot import a1_mjcf_path

            video = VideoRecorder(
                args.video,
                mjcf_path=a1_mjcf_path(),
                joint_names=env.sim.joint_names,
                ambient_C=args.ambient,
                t_max_C=float(env.t_max),
                payload_kg=args.payload,
            )
            loggers.append(stack.enter_context(video))
        with SimProgress(args.seconds, desc="play", enabled=False if args.quiet else None) as bar:
            result = run(
                env,
                policy,
                scenario,
                t_protect=float(spec["t_max_C"]),
                telemetry=_StepLoggers(loggers),
                progress=bar,
            )
    layout = resource_path("foxglove", "a1_thermal_layout.json")
    print(f"telemetry: {mcap} (open it in Foxglove with the layout {layout})")
    if args.video:
        print(f"video: {args.video} ({video.frame_count} frames)")
    if not args.no_plots:
        from legged_thermal.eval.plots import make_plots

        for path in make_plots([mcap], mcap.with_suffix("")):
            print(f"plot: {path}")
    summary = {k: result[k] for k in ("vx_mean", "vx_error_mean", "max_temperature_C", "falls", "tripped")}
    print(json.dumps({**summary, "run_info": run_info(device, args.seed)}))
    return 0
