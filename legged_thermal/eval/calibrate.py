"""Calibrate the Joule coefficient so that a policy trips overheat protection after a target time.

The paper's baseline stopped after about 7 minutes with a 3 kg payload at 1 m/s. Its thermal
parameters are not public, so the project calibrates: the baseline policy walks the endurance scenario
for a short while with protection off and its per-step RMS torques and joint speeds are recorded; the
thermal network is then replayed over that (cyclically repeated) trace for a grid of Joule coefficients
at once, and the coefficient whose median time to protection equals the target is interpolated.

A Joule coefficient k_j is simulated by scaling the torque input: k_j tau^2 = k_0 (sqrt(k_j / k_0) tau)^2.

    python -m legged_thermal.eval.calibrate --policy P --target-minutes 7 --json [--write]
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch

from legged_thermal.cli import (
    ArgumentParser,
    device_name,
    finite_float,
    non_negative_float,
    policy_path,
    positive_float,
    positive_int,
    run_main,
)
from legged_thermal.eval.scenario import load_policy_for_eval, rollout
from legged_thermal.progress import SimProgress, add_quiet_argument
from legged_thermal.scenario.config import Scenario

DEFAULT_GRID = tuple(float(k) for k in np.geomspace(0.1, 4.0, 48))
"""Joule coefficients tried [W/Nm^2]."""
WARMUP_S = 3.0
"""Walking before the recorded trace [s]."""


def record_trace(
    env: Any, policy: Any, seconds: float, warmup_s: float, *, progress: SimProgress | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """RMS torques and joint speeds (T, N, 12) of ``policy`` walking in ``env``, after ``warmup_s``;
    ``progress`` gets the steps."""
    taus, speeds = [], []
    warmup = round(warmup_s / env.dt)

    def record(step: int, *_: Any) -> None:
        if progress is not None:
            progress.update((step + 1) * env.dt, env)
        if step >= warmup:
            taus.append(env.sim.torque_rms.detach().cpu().clone())
            speeds.append(torch.abs(env.sim.joint_vel).detach().cpu().clone())

    steps = warmup + round(seconds / env.dt)
    rollout(env, policy, steps, record)
    if progress is not None:
        progress.finish(steps * env.dt, env)
    return torch.stack(taus), torch.stack(speeds)


def minutes_to_protection_grid(
    params: Any,
    tau_rms: torch.Tensor,
    joint_speed: torch.Tensor,
    grid: tuple[float, ...],
    *,
    minutes: float,
    init_temp: float,
    ambient: float,
    t_protect: float,
    dt: float,
    progress: SimProgress | None = None,
) -> np.ndarray:
    """Minutes to the first motor reaching ``t_protect`` per (grid value, env); inf where never.

    Args:
        params: thermal parameters (their Joule coefficient is the reference k_0).
        tau_rms, joint_speed: recorded traces (T, N, 12), repeated cyclically.
        grid: Joule coefficients to try [W/Nm^2].
        progress: Gets the replayed time.
    """
    from legged_thermal.thermal import ThermalNetwork

    steps, n, _ = tau_rms.shape
    g = len(grid)
    scale = torch.tensor([math.sqrt(k / params.joule_coeff) for k in grid], dtype=torch.float32)
    scale = scale.repeat_interleave(n).unsqueeze(1)  # (g * n, 1): grid-major
    network = ThermalNetwork(params, g * n, "cpu", dt=dt)
    every_env = torch.ones(g * n, dtype=torch.bool)
    network.reset(every_env, torch.full((g * n, 12), init_temp), torch.full((g * n,), ambient))
    first = torch.full((g * n,), math.inf, dtype=torch.float64)
    replayed_s = 0.0
    for step in range(round(minutes * 60.0 / dt)):
        k = step % steps
        temperature, _ = network.step(tau_rms[k].repeat(g, 1) * scale, joint_speed[k].repeat(g, 1))
        hot = (temperature >= t_protect).any(dim=1) & torch.isinf(first)
        first[hot] = (step + 1) * dt / 60.0
        replayed_s = (step + 1) * dt
        if progress is not None:
            progress.update(replayed_s)
        if step % 500 == 0 and not torch.isinf(first).any():
            break
    if progress is not None:
        progress.finish(replayed_s)
    return first.view(g, n).numpy()


def interpolate_coefficient(
    grid: tuple[float, ...], median_minutes: np.ndarray, target: float
) -> float | None:
    """The Joule coefficient whose median time to protection is ``target`` (log-linear), or None."""
    for i in range(len(grid) - 1):
        a, b = median_minutes[i], median_minutes[i + 1]
        if np.isfinite(b) and (not np.isfinite(a) or a >= target) and b <= target:
            if not np.isfinite(a):
                return grid[i + 1]
            w = (a - target) / (a - b) if a != b else 0.0
            return float(math.exp(math.log(grid[i]) + w * (math.log(grid[i + 1]) - math.log(grid[i]))))
    return None


def write_calibration(toml_path: Path, joule_coeff: float, procedure: str) -> None:
    """Record a calibrated Joule coefficient in the ``[calibration]`` section of a thermal file."""
    text = toml_path.read_text()
    today = datetime.date.today().isoformat()
    replacements = {
        r"^status = .*$": 'status = "calibrated"',
        r"^procedure = .*$": f"procedure = {json.dumps(procedure)}",
        r"^date = .*$": f'date = "{today}"',
        r"^#? ?joule_coeff = .*$": (
            f"joule_coeff = {joule_coeff:.4f}   # [W/(N m)^2] calibrated Joule coefficient"
        ),
    }
    header = re.search(r"^\[calibration\][ \t]*$", text, flags=re.MULTILINE)
    if header is None:
        raise ValueError(f"{toml_path}: no [calibration] section")
    section_start = header.start()
    head, calibration = text[:section_start], text[section_start:]
    for pattern, new in replacements.items():
        calibration, count = re.subn(pattern, new, calibration, count=1, flags=re.MULTILINE)
        if count == 0:
            raise ValueError(f"{toml_path}: [calibration] has no line matching {pattern!r}")
    toml_path.write_text(head + calibration)


def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--policy",
        default="a1_baseline",
        help="exported baseline policy.pt, or a shipped policy's name (default: a1_baseline)",
    )
    p.add_argument(
        "--target-minutes", type=positive_float, default=7.0, help="median time to protection (default 7)"
    )
    p.add_argument(
        "--record-seconds", type=positive_float, default=40.0, help="walking recorded (default 40 s)"
    )
    p.add_argument("--minutes", type=positive_float, default=30.0, help="longest replay (default 30)")
    p.add_argument("--payload", type=non_negative_float, default=3.0)
    p.add_argument("--vx", type=finite_float, default=1.0)
    p.add_argument("--ambient", type=finite_float, default=25.0)
    p.add_argument("--init-temp", type=finite_float, default=35.0)
    p.add_argument("--num-envs", type=positive_int, default=16)
    p.add_argument("--device", type=device_name, help="cuda or cpu (default: cuda when present)")
    p.add_argument("--write", action="store_true", help="record the result in the thermal parameter file")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line, last")
    add_quiet_argument(p)
    args = p.parse_args(argv)

    from legged_thermal.device import default_device
    from legged_thermal.provenance import run_info
    from legged_thermal.thermal.params import default_params_path

    device = args.device or default_device()
    scenario = Scenario(
        minutes=args.record_seconds / 60.0 + 0.1,
        payload=args.payload,
        command=(args.vx, 0.0, 0.0),
        ambient=args.ambient,
        init_temp=args.init_temp,
        num_envs=args.num_envs,
    )
    env, policy, spec = load_policy_for_eval(policy_path(args.policy), scenario, device)
    params = env.thermal.params
    t_protect = float(spec["t_max_C"])
    walked_s = WARMUP_S + args.record_seconds
    enabled = False if args.quiet else None
    with SimProgress(walked_s + args.minutes * 60.0, desc="calibration", enabled=enabled) as bar:
        bar.begin("walking")
        tau, speed = record_trace(env, policy, args.record_seconds, warmup_s=WARMUP_S, progress=bar)
        bar.begin("thermal replay", offset_s=walked_s)
        minutes = minutes_to_protection_grid(
            params,
            tau,
            speed,
            DEFAULT_GRID,
            minutes=args.minutes,
            init_temp=args.init_temp,
            ambient=args.ambient,
            t_protect=t_protect,
            dt=env.dt,
            progress=bar,
        )
    median = np.median(minutes, axis=1)
    k = interpolate_coefficient(DEFAULT_GRID, median, args.target_minutes)
    names = list(env.sim.joint_names)
    rms = torch.sqrt(torch.mean(tau**2, dim=(0, 1)))
    result = {
        "joule_coeff": None if k is None else round(k, 4),
        "reference_joule_coeff": params.joule_coeff,
        "target_minutes": args.target_minutes,
        "torque_rms_Nm": {n: round(float(v), 3) for n, v in zip(names, rms, strict=True)},
        "grid": [round(g, 4) for g in DEFAULT_GRID],
        "median_minutes": [None if not np.isfinite(m) else round(float(m), 3) for m in median],
        "policy": args.policy,
        "scenario": {
            "payload_kg": args.payload,
            "vx": args.vx,
            "ambient_C": args.ambient,
            "init_temp_C": args.init_temp,
            "num_envs": args.num_envs,
        },
        "run_info": run_info(device, scenario.seed),
    }
    print(f"calibrated Joule coefficient: {result['joule_coeff']} W/Nm^2 for {args.target_minutes:g} min")
    if args.write and k is not None:
        procedure = (
            f"legged_thermal.eval.calibrate: {args.policy} walked {args.record_seconds:g} s at "
            f"{args.vx:g} m/s with {args.payload:g} kg ({args.num_envs} envs, ambient {args.ambient:g} C, "
            f"start {args.init_temp:g} C); median time to {t_protect:g} C = {args.target_minutes:g} min"
        )
        write_calibration(default_params_path(), k, procedure)
        print(f"written to {default_params_path()}")
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(run_main(main))
