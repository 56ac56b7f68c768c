"""Policies side by side in the endurance scenario: a time-lapse video of who overheats, and when.

Each policy (2 to 4: shipped names or exported ``policy.pt`` files) walks the scenario of
:mod:`legged_thermal.eval.endurance` with one robot on plain MuJoCo (CPU): 1 m/s with a 3 kg payload,
motors from 35 C at 25 C ambient, overheat protection at the policy's T_max; a fall stops a robot too.
The robots are stepped in lockstep, and every ``speedup / fps`` simulated seconds each is drawn by
:class:`~legged_thermal.eval.video.FrameRenderer` (each motor's link coloured by its temperature) under a
header: the policy's label, the simulated time, the hottest motor, the robot's state (walking, overheat
protection at M.M min, fell at M.M min) and the colour scale from ambient (blue) to T_max (red). A robot
that stopped keeps its last frame. The panels side by side are one frame of the mp4, encoded as it is
drawn; ``--still`` writes the last frame as a PNG too. The run ends at ``--minutes`` or once every robot
has stopped, with one line per policy: when it stopped, and its hottest motor's peak. It needs an OpenGL
context and the encoder, as ``play.py --video`` does (:mod:`legged_thermal.eval.video`).

    python -m legged_thermal.eval.side_by_side --policy a1_baseline --policy a1_thermal \\
        --minutes 30 --speedup 60 --out docs/media/baseline_vs_thermal.mp4 \\
        --still docs/media/baseline_vs_thermal.png
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from legged_thermal import cli
from legged_thermal.scenario.config import Scenario

HEADER_PX = 72
"""Height of a panel's header [px]; with the default 360 px render a panel is 432 px, 27 blocks of 16."""
MAX_POLICIES = 4
BACKGROUND = (30, 32, 36)
STATE_RGB = {"walking": (120, 220, 120), "overheat": (255, 80, 70), "fell": (255, 170, 60)}
"""Colour of the state line by its first word; any other state is drawn white."""
Reading = tuple[str, float]
"""A name and a number: the policy's label and the time [s], a motor and its temperature [C]."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from legged_thermal.progress import add_quiet_argument

    p = cli.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--policy",
        action="append",
        required=True,
        help=f"a shipped policy's name or an exported policy.pt; give it 2 to {MAX_POLICIES} times",
    )
    p.add_argument("--labels", help="comma-separated panel labels, one per --policy (default: their names)")
    p.add_argument("--out", required=True, metavar="OUT.mp4", help="the video to write")
    p.add_argument("--still", metavar="OUT.png", help="also write the last frame to this PNG")
    for flag, kind, default, text in (
        ("--minutes", cli.positive_float, 30.0, "simulated minutes"),
        ("--speedup", cli.positive_float, 60.0, "simulated seconds per second of video"),
        ("--fps", cli.positive_int, 25, "video frames per second"),
        ("--width", cli.positive_int, 480, "panel width [px], even"),
        ("--height", cli.positive_int, 360, "panel height below its header [px], even"),
        ("--quality", cli.positive_float, 5.0, "encoder quality, 1 (smallest file) to 10"),
        ("--payload", cli.non_negative_float, 3.0, "payload on the back [kg]"),
        ("--vx", cli.finite_float, 1.0, "forward command [m/s]"),
        ("--ambient", cli.finite_float, 25.0, "ambient temperature [C]"),
        ("--init-temp", cli.finite_float, 35.0, "initial motor temperature [C]"),
        ("--seed", int, 0, "seed of the simulator and sensor noise"),
    ):
        p.add_argument(flag, type=kind, default=default, help=f"{text} (default {default:g})")
    add_quiet_argument(p)
    args = p.parse_args(argv)
    if not 2 <= len(args.policy) <= MAX_POLICIES:
        p.error(f"--policy given {len(args.policy)} times: expected 2 to {MAX_POLICIES} policies")
    args.labels = args.labels.split(",") if args.labels else [default_label(a) for a in args.policy]
    if len(args.labels) != len(args.policy):
        p.error(f"--labels has {len(args.labels)} labels: expected one per --policy ({len(args.policy)})")
    for flag in ("width", "height"):
        if getattr(args, flag) % 2:
            p.error(f"--{flag} {getattr(args, flag)}: expected an even number of pixels")
    if not 1.0 <= args.quality <= 10.0:
        p.error(f"--quality {args.quality:g}: expected a number from 1 to 10")
    if not args.out.endswith(".mp4"):
        p.error(f"--out {args.out!r}: expected a file name ending in .mp4")
    if args.still is not None and not args.still.endswith(".png"):
        p.error(f"--still {args.still!r}: expected a file name ending in .png")
    return args


def default_label(policy: str) -> str:
    """A panel's label for a ``--policy``: a shipped policy's name, else the folder of the run it names
    (``logs/<task>/<run>/exported/policy.pt`` gives ``<run>``)."""
    path = Path(policy)
    if "/" not in policy and not policy.endswith(".pt"):
        return policy
    folder = path.parent.parent if path.parent.name == "exported" else path.parent
    return folder.name or policy


@functools.cache
def _font(size: int) -> Any:
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def panel(
    image: np.ndarray, title: Reading, motor: Reading, state: str, scale: tuple[float, float]
) -> np.ndarray:
    """A robot's render under its header.

    Args:
        image: (H, W, 3) uint8 RGB render.
        title: The policy's label and the simulated time [s] (drawn mm:ss).
        motor: The hottest motor's name and temperature [C].
        state: ``walking``, ``overheat protection at M.M min``, ``fell at M.M min``, ...
        scale: Ambient and T_max [C], the ends of the colour legend.

    Returns:
        (:data:`HEADER_PX` + H, W, 3) uint8 RGB.
    """
    from PIL import Image, ImageDraw

    from legged_thermal.telemetry.scene import temperature_rgb

    (label, time_s), (name, temperature_C), (ambient_C, t_max_C) = title, motor, scale
    width = image.shape[1]
    header = Image.new("RGB", (width, HEADER_PX), BACKGROUND)
    draw = ImageDraw.Draw(header)
    big, small = _font(18), _font(15)
    clock = f"{int(time_s // 60):02d}:{int(time_s % 60):02d}"
    draw.text((10, 5), label, fill="white", font=big)
    draw.text((width - 10, 5), clock, fill="white", font=big, anchor="ra")
    motor_rgb = tuple(int(255 * c) for c in temperature_rgb(temperature_C, ambient_C, t_max_C))
    draw.text((10, 29), f"hottest {name}", fill=(210, 210, 210), font=small)
    x = 10 + draw.textlength(f"hottest {name} ", font=small)
    draw.text((x, 29), f"{temperature_C:.1f} C", fill=motor_rgb, font=small)
    draw.text((10, 50), state, fill=STATE_RGB.get(state.split()[0], (255, 255, 255)), font=small)
    bar_w = min(120, width // 4)  # the legend: ambient C [blue ... red] T_max C, at the right
    bar_x = int(width - 16 - draw.textlength(f"{t_max_C:g} C", font=small)) - bar_w
    bar = temperature_rgb(np.linspace(ambient_C, t_max_C, bar_w), ambient_C, t_max_C)
    header.paste(Image.fromarray(np.repeat((255 * bar[None]).astype(np.uint8), 10, axis=0)), (bar_x, 34))
    draw.text((bar_x - 6, 30), f"{ambient_C:g} C", fill=(210, 210, 210), font=small, anchor="ra")
    draw.text((width - 10, 30), f"{t_max_C:g} C", fill=(210, 210, 210), font=small, anchor="ra")
    return np.concatenate([np.asarray(header), image], axis=0)


class _Robot:
    """One policy's robot on plain MuJoCo (a renderer of ``size`` px to free, :meth:`close`), its panel."""

    def __init__(self, source: Path, label: str, scenario: Scenario, size: tuple[int, int]) -> None:
        from legged_thermal.errors import InputError
        from legged_thermal.eval.scenario import load_policy_for_eval, make_tally
        from legged_thermal.eval.video import FrameRenderer
        from legged_thermal.sim.robot import robot_mjcf_path

        self.env, self.policy, spec = load_policy_for_eval(source, scenario, "cpu")
        self.label, self.t_max_C, ambient = label, float(spec["t_max_C"]), scenario.ambient
        if not self.t_max_C > ambient:
            raise InputError(f"--ambient {ambient:g} C: expected below {label}'s T_max {self.t_max_C:g} C")
        self.tally = make_tally(self.env, scenario, self.t_max_C)
        self.renderer = FrameRenderer(
            mjcf_path=robot_mjcf_path(scenario.robot),
            joint_names=self.env.sim.joint_names,
            ambient_C=ambient,
            t_max_C=self.t_max_C,
            payload_kg=scenario.payload,
            width=size[0],
            height=size[1],
        )
        self.close = self.renderer.close
        self.obs = self.env.get_observations()
        self.image: np.ndarray | None = None
        self.motor, self.state = ("", 0.0), "walking"

    def render(self) -> None:
        """Film the robot as it is now, with its hottest motor."""
        self.image = self.renderer.render_snapshot(self.env.snapshot())
        temperature = self.env.thermal.motor_temperature[0]
        j = int(temperature.argmax())
        self.motor = (str(self.env.sim.joint_names[j]), float(temperature[j]))

    def stop(self, minutes: float) -> None:
        """Freeze the panel: on the robot at protection, on the frame before a fall (the env restarted it)."""
        if bool(self.tally.tripped[0]):
            self.render()
        self.state = f"{self.stopped_by()} at {minutes:.1f} min"

    def stopped_by(self) -> str:
        """What stopped the robot (it has stopped)."""
        if bool(self.tally.tripped[0]):
            return "overheat protection"
        return "fell" if bool(self.tally.fell[0]) else "simulation failed"

    def summary(self) -> str:
        """One line: when the robot stopped, and its hottest motor's peak while walking."""
        tally, names = self.tally, self.env.sim.joint_names
        minutes = float(tally.stop_step[0]) * self.env.dt / 60.0
        outcome = f"walked {minutes:.2f} min, no protection trip, no fall"
        if bool(tally.stopped[0]):
            outcome = f"{self.stopped_by()} at {minutes:.2f} min"
        peak = tally.max_temperature[0]
        j = int(peak.argmax())
        hottest = f"hottest motor {names[j]} peak {float(peak[j]):.1f} C (T_max {self.t_max_C:g} C)"
        return f"{self.label}: {outcome}; {hottest}"


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from legged_thermal.cli import policy_path
    from legged_thermal.eval.video import VideoUnavailableError, check_available, prefer_headless_gl
    from legged_thermal.interrupts import interrupt_on_sigterm

    interrupt_on_sigterm()
    sources = [policy_path(name) for name in args.policy]
    prefer_headless_gl()  # before anything imports mujoco, which reads MUJOCO_GL at import
    try:
        check_available()
    except VideoUnavailableError as error:
        print(f"{cli.prog_name()}: {error}", file=sys.stderr)
        return 2
    import torch

    from legged_thermal.eval.video import open_mp4
    from legged_thermal.progress import SimProgress

    torch.set_num_threads(1)  # one robot per env: a second thread only adds synchronisation
    fields = {name: getattr(args, name) for name in ("minutes", "payload", "ambient", "init_temp", "seed")}
    scenario = Scenario(**fields, command=(args.vx, 0.0, 0.0), num_envs=1, backend="mujoco")
    panel_px = (args.width, args.height)
    interval_s = args.speedup / args.fps
    start = time.perf_counter()
    with contextlib.ExitStack() as stack:
        robots = []
        for source, label in zip(sources, args.labels, strict=True):
            robots.append(stack.enter_context(contextlib.closing(_Robot(source, label, scenario, panel_px))))
        size = (args.width * len(robots), HEADER_PX + args.height)
        print(f"side by side: {', '.join(args.labels)}, {args.minutes:g} min at {args.speedup:g}x")
        video = open_mp4(args.out, *size, fps=args.fps, quality=args.quality)
        stack.enter_context(contextlib.closing(video))
        bar = SimProgress(args.minutes * 60.0, desc="side-by-side", enabled=False if args.quiet else None)
        stack.enter_context(bar)
        written, frame = 0, None
        walking = torch.ones(len(robots), dtype=torch.bool)

        def write(t_s: float, *, last: bool = False) -> None:
            """Send the frames due by simulated time ``t_s`` (with ``last``: at least one)."""
            nonlocal written, frame
            due = math.floor(t_s / interval_s + 1e-6) + 1 - written
            if due <= 0 and not last:
                return
            for robot in robots:
                if robot.state == "walking":
                    robot.render()
            panels = [
                panel(r.image, (r.label, t_s), r.motor, r.state, (args.ambient, r.t_max_C)) for r in robots
            ]
            frame = np.ascontiguousarray(np.concatenate(panels, axis=1))
            frame[:, args.width :: args.width] = BACKGROUND  # a line between panels
            for _ in range(max(due, 1)):
                video.send(frame)
            written += max(due, 1)

        dt, t_s = robots[0].env.dt, 0.0
        with torch.inference_mode():
            write(0.0)
            for step in range(robots[0].tally.num_steps):
                for i, robot in enumerate(robots):
                    if robot.state != "walking":
                        continue
                    robot.obs, _, dones, extras = robot.env.step(robot.policy(robot.obs["policy"]))
                    robot.tally.update(step, dones, extras["time_outs"], extras.get("nonfinite"))
                    if bool(robot.tally.stopped[0]):
                        robot.stop((step + 1) * dt / 60.0)
                        walking[i] = False
                t_s = (step + 1) * dt
                bar.update(t_s, None, walking)
                if not bool(walking.any()):
                    write(t_s, last=True)
                    break
                write(t_s)
            bar.finish(t_s, None, walking)
    for robot in robots:
        print(robot.summary())
    wall_s = time.perf_counter() - start
    print(f"video: {args.out}, {written} frames of {size[0]}x{size[1]} px ({wall_s:.0f} s wall time)")
    if args.still is not None:
        from PIL import Image

        Path(args.still).parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(frame).save(args.still, optimize=True)
        print(f"still: {args.still} (the last frame)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run_main(main))
