"""Throughput benchmarks. The last line printed is one JSON object with the result.

    python -m legged_thermal.bench --mode physics --device cuda --num-envs 8192 --steps 500

Modes are functions in ``MODES`` (``name -> fn(args) -> dict``); add ``env``, ``train`` and ``all``
there. Heavy imports (torch, warp, newton) happen inside the mode functions so that ``--help`` is fast.
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import sys
import time
from collections.abc import Callable
from typing import Any


def _device_name(device: str) -> str:
    import torch

    if device.startswith("cuda"):
        return torch.cuda.get_device_name(torch.device(device))
    return f"cpu ({platform.processor() or platform.machine()}, {torch.get_num_threads()} threads)"


def _synchronize(device: str) -> None:
    import torch
    import warp as wp

    if device.startswith("cuda"):
        wp.synchronize_device(device)
        torch.cuda.synchronize(torch.device(device))


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for package in ("newton", "warp-lang", "mujoco-warp", "mujoco", "torch"):
        try:
            out[package] = version(package)
        except PackageNotFoundError:
            out[package] = "missing"
    return out


def bench_physics(args: argparse.Namespace) -> dict[str, Any]:
    """Bare simulator: random PD targets (default pose + uniform +-0.2 rad, new every step, on device)."""
    import torch

    from legged_thermal.sim import A1Sim, SimConfig

    cfg = SimConfig(terrain=args.terrain, use_cuda_graph=not args.no_graph)
    t0 = time.perf_counter()
    sim = A1Sim(cfg, args.num_envs, args.device, seed=args.seed)
    _synchronize(args.device)
    setup_s = time.perf_counter() - t0

    generator = torch.Generator(device=sim.device).manual_seed(args.seed)
    noise = torch.empty(args.num_envs, 12, device=sim.device)
    default = sim.default_joint_pos.expand(args.num_envs, -1)

    def step() -> None:
        noise.uniform_(-args.noise, args.noise, generator=generator)
        sim.step(default + noise)

    for _ in range(args.warmup):
        step()
    _synchronize(args.device)
    t0 = time.perf_counter()
    for _ in range(args.steps):
        step()
    _synchronize(args.device)
    elapsed = time.perf_counter() - t0

    return {
        "mode": "physics",
        "device": args.device,
        "gpu_name": _device_name(args.device),
        "num_envs": args.num_envs,
        "steps": args.steps,
        "warmup": args.warmup,
        "env_steps_per_s": args.steps * args.num_envs / elapsed,
        "control_steps_per_s": args.steps / elapsed,
        "realtime_factor": args.steps * args.num_envs * cfg.control_dt / elapsed,
        "elapsed_s": elapsed,
        "setup_s": setup_s,
        "base_height_mean": float(sim.base_pos[:, 2].mean() - sim.env_origins[:, 2].mean()),
        "upright_fraction": float((sim.projected_gravity_b[:, 2] < -0.7).float().mean()),
        "terrain": cfg.terrain,
        "cuda_graph": sim._graph is not None,
        "sim": {
            "sim_dt": cfg.sim_dt,
            "decimation": cfg.decimation,
            "solver_iterations": cfg.solver_iterations,
            "ls_iterations": cfg.ls_iterations,
            "nconmax": cfg.nconmax,
            "njmax": cfg.njmax,
        },
        "versions": _versions(),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


MODES: dict[str, Callable[[argparse.Namespace], dict[str, Any]]] = {"physics": bench_physics}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m legged_thermal.bench", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--mode", choices=sorted(MODES), default="physics", help="what to measure")
    parser.add_argument("--device", default="cuda", help="cpu, cuda or cuda:N")
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=500, help="timed control steps")
    parser.add_argument("--warmup", type=int, default=20, help="untimed control steps after setup")
    parser.add_argument("--task", default=None, help="task name (env/train modes)")
    parser.add_argument("--terrain", choices=("plane", "heightfield"), default="plane")
    parser.add_argument("--noise", type=float, default=0.2, help="physics mode: target noise [rad]")
    parser.add_argument("--no-graph", action="store_true", help="disable CUDA graph capture")
    parser.add_argument("--seed", type=int, default=0)
    return parser


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = build_parser().parse_args(argv)
    result = MODES[args.mode](args)
    sys.stdout.flush()
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
