"""Throughput benchmarks. The last line printed is one JSON object with the result.

    python -m legged_thermal.bench --mode physics --device cuda --num-envs 8192 --steps 500

Modes are functions in ``MODES`` (``name -> fn(args) -> dict``); add ``env``, ``train`` and ``all``
there. Heavy imports (torch, warp, newton) happen inside the mode functions so that ``--help`` is fast.

On CUDA, ``env``, ``train`` and ``all`` also measure the CUDA-graph settings (``env.graph_step`` and
``train.ppo.graph_update``) in the same process, after the eager ones, and report both and their ratio
(``graph_*`` keys); ``train`` and ``all`` also check one rollout and one update eagerly and captured from
the same state (``graph_check``, :mod:`legged_thermal.bench_graphs`). ``--eager-only`` skips them; on a CPU
they are skipped with a note. ``pair`` trains the task eagerly ``--eager-runs`` times and with both graph
settings from the same seed, to show that the graphs learn as eager training does (:func:`bench_pair`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from legged_thermal import bench_graphs
from legged_thermal.cli import (
    ArgumentParser,
    device_name,
    finite_float,
    int_at_least,
    non_negative_int,
    positive_int,
    run_main,
)
from legged_thermal.device import default_device


def _synchronize(device: str) -> None:
    import torch
    import warp as wp

    if device.startswith("cuda"):
        wp.synchronize_device(device)
        torch.cuda.synchronize(torch.device(device))


def _task_config(args: argparse.Namespace, extra: Sequence[str] = ()) -> Any:
    """The task's resolved config with the bench's env count (and ``--set`` overrides, then ``extra``)."""
    from legged_thermal.config import build
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.envs.tasks import TASKS

    overrides = [f"env.num_envs={args.num_envs}", f"seed={args.seed}", *args.set]
    if args.terrain:
        overrides.append(f'sim.terrain="{args.terrain}"')
    if args.no_graph:
        overrides.append("sim.use_cuda_graph=false")
    return build(TaskConfig, TASKS.get(args.task).files(), [*overrides, *extra])


def _gpu_memory_used_gb(device: str) -> float | None:
    """Memory in use on the GPU by every allocator (torch and Warp) [GB]; None on the CPU."""
    import torch

    if not device.startswith("cuda"):
        return None
    free, total = torch.cuda.mem_get_info(torch.device(device))
    return (total - free) / 1e9


def _header(args: argparse.Namespace, mode: str) -> dict[str, Any]:
    """What was measured and where: the mode and size, then the run's provenance record."""
    from legged_thermal.provenance import run_info

    info = run_info(args.device, args.seed)
    return {
        "mode": mode,
        "num_envs": args.num_envs,
        "task": args.task,
        "gpu_name": info["device_name"],
        **info,
    }


def bench_physics(args: argparse.Namespace) -> dict[str, Any]:
    """Bare simulator: random PD targets (default pose + uniform +-0.2 rad, new every step, on device)."""
    import torch

    from legged_thermal.sim import A1Sim

    cfg = _task_config(args).sim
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
        **_header(args, "physics"),
        "steps": args.steps,
        "warmup": args.warmup,
        "env_steps_per_s": args.steps * args.num_envs / elapsed,
        "control_steps_per_s": args.steps / elapsed,
        "realtime_factor": args.steps * args.num_envs * cfg.control_dt / elapsed,
        "elapsed_s": elapsed,
        "setup_s": setup_s,
        "base_height_mean": float(sim.base_height.mean()),
        "upright_fraction": float((sim.projected_gravity_b[:, 2] < -0.7).float().mean()),
        "terrain": cfg.terrain,
        "cuda_graph": sim._graph is not None,
        "sim": {
            "sim_dt": cfg.sim_dt,
            "decimation": cfg.decimation,
            "solver_iterations": cfg.solver_iterations,
            "ls_iterations": cfg.ls_iterations,
            "nconmax": cfg.contact_capacity[0],
            "njmax": cfg.contact_capacity[1],
        },
        "gpu_memory_used_gb": _gpu_memory_used_gb(args.device),
    }


def _timed_wrapper(fn: Callable, totals: dict[str, float], name: str, device: str) -> Callable:
    """``fn`` that adds its synchronised wall time to ``totals[name]`` (for the profile pass only)."""

    def timed(*a: Any, **k: Any) -> Any:
        _synchronize(device)
        t0 = time.perf_counter()
        out = fn(*a, **k)
        _synchronize(device)
        totals[name] = totals.get(name, 0.0) + time.perf_counter() - t0
        return out

    return timed


def _profile_env_step(env: Any, actions: Callable[[], Any], steps: int, device: str) -> dict[str, float]:
    """Where one env step's time goes [ms per step]: physics, thermal, rewards, observations, rest.

    The parts are timed with a device synchronisation around each, so they add up to more than an
    unprofiled step; this pass is separate from the throughput measurement.
    """
    totals: dict[str, float] = {}
    parts = {
        "physics": (env.sim, "step"),
        "thermal": (env.thermal, "step"),
        "rewards": (env.reward_manager, "compute"),
        "observations": (env, "_frame"),
        "resets": (env, "reset_envs"),
    }
    originals = {name: getattr(obj, attr) for name, (obj, attr) in parts.items()}
    for name, (obj, attr) in parts.items():
        setattr(obj, attr, _timed_wrapper(originals[name], totals, name, device))
    try:
        step = _timed_wrapper(env.step, totals, "total", device)
        for _ in range(steps):
            step(actions())
    finally:
        for obj, attr in parts.values():
            delattr(obj, attr)  # the instance attribute set above; the method shows through again
    ms = {name: 1e3 * t / steps for name, t in totals.items()}
    ms["other"] = ms["total"] - sum(v for k, v in ms.items() if k != "total")
    return {k: round(v, 3) for k, v in ms.items()}


def _make_env(args: argparse.Namespace) -> Any:
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    return A1ThermalEnv(_task_config(args), device=args.device)


def bench_env(args: argparse.Namespace, env: Any = None) -> dict[str, Any]:
    """Full ``env.step`` with random actions (standard normal, new every step, on device)."""
    import torch

    t0 = time.perf_counter()
    env = env or _make_env(args)
    _synchronize(args.device)
    setup_s = time.perf_counter() - t0
    generator = torch.Generator(device=env.device).manual_seed(args.seed)
    actions = torch.empty(env.num_envs, env.num_actions, device=env.device)

    def sample() -> Any:
        return actions.normal_(generator=generator)

    with torch.inference_mode():
        for _ in range(args.warmup):
            env.step(sample())
        _synchronize(args.device)
        t0 = time.perf_counter()
        for _ in range(args.steps):
            env.step(sample())
        _synchronize(args.device)
        elapsed = time.perf_counter() - t0
        profile = _profile_env_step(env, sample, min(args.steps, 50), args.device) if args.profile else None
    obs = env.get_observations()
    eager_steps_per_s = args.steps * env.num_envs / elapsed
    graphs: dict[str, Any] = {"graphs": bench_graphs.CPU_NOTE}
    if bench_graphs.graphs_wanted(args):

        def measure() -> dict[str, Any]:
            graph = bench_graphs.env_steps(args, env, _synchronize)
            return {
                "graph_env_steps_per_s": graph["env_steps_per_s"],
                "graph_elapsed_s": graph["elapsed_s"],
                "graph_speedup": graph["env_steps_per_s"] / eager_steps_per_s,
            }

        graphs = bench_graphs.guarded(measure)
    elif args.eager_only:
        graphs = {"graphs": "skipped (--eager-only)"}
    return {
        **_header(args, "env"),
        "steps": args.steps,
        "env_steps_per_s": eager_steps_per_s,
        "elapsed_s": elapsed,
        "setup_s": setup_s,
        **graphs,
        "obs_dims": {str(k): int(v.shape[-1]) for k, v in obs.items()},
        "base_height_mean": float(env.sim.base_height.mean()),
        "profile_ms_per_step": profile,
        "gpu_memory_used_gb": _gpu_memory_used_gb(args.device),
    }


def _finite_or_none(value: float | None) -> float | None:
    """A logged value, null when absent or not finite (no episode ended yet: no mean reward)."""
    return value if value is not None and math.isfinite(value) else None


def _train_run(args: argparse.Namespace, env: Any, *, graphs: bool) -> dict[str, Any]:
    """Timed PPO iterations after untimed ones, eager or with the graph settings (on the same env)."""
    import gc
    import tempfile

    from legged_thermal.learning.runner import make_runner

    settings = bench_graphs.GRAPH_SETTINGS if graphs else ()
    quiet = ['train.runner.console="quiet"', 'train.runner.logger="tensorboard"']
    cfg = _task_config(args, [*quiet, *(s for s in settings if s.startswith("train."))])
    perf: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory() as log_dir:
        runner = make_runner(
            env, cfg.train, log_dir, on_iteration=lambda it, s: perf.append(s), graph_step=graphs
        )
        runner.learn(args.warmup_iterations, init_at_random_ep_len=True)  # compile, allocate, capture
        _synchronize(args.device)
        t0 = time.perf_counter()
        runner.learn(args.iterations)
        _synchronize(args.device)
        elapsed = time.perf_counter() - t0
    del runner
    gc.collect()  # the eager runner's storage and models, before the next run allocates its own
    timed = perf[-args.iterations :]
    steps = args.iterations * cfg.train.runner.num_steps_per_env * env.num_envs
    collection = sum(p.get("Perf/collection_time", 0.0) for p in timed)
    learning = sum(p.get("Perf/learning_time", 0.0) for p in timed)
    return {
        "num_steps_per_env": cfg.train.runner.num_steps_per_env,
        "env_steps_per_s": steps / elapsed,
        "elapsed_s": elapsed,
        "profile_s_per_iteration": {
            "collection": round(collection / args.iterations, 4),
            "learning": round(learning / args.iterations, 4),
        },
        "mean_reward": timed[-1].get("Train/mean_reward") if timed else None,
        "per_iteration": {key: [_finite_or_none(p.get(key)) for p in perf] for key in bench_graphs.PAIR_KEYS},
    }


def bench_train(args: argparse.Namespace, env: Any = None) -> dict[str, Any]:
    """Full PPO iterations: rollout with the real policy, HIO update, PPO update; on CUDA then with the
    graph settings on the same env, and the eager-versus-captured check (:mod:`legged_thermal.bench_graphs`).

    ``env_steps_per_s`` counts every env step collected per second of wall time, learning included.
    """
    env = env or _make_env(args)
    eager = _train_run(args, env, graphs=False)
    graphs: dict[str, Any] = {
        "graphs": bench_graphs.CPU_NOTE if not args.eager_only else "skipped (--eager-only)"
    }
    if bench_graphs.graphs_wanted(args):

        def measure() -> dict[str, Any]:
            graph = _train_run(args, env, graphs=True)
            return {
                "graph_env_steps_per_s": graph["env_steps_per_s"],
                "graph_elapsed_s": graph["elapsed_s"],
                "graph_speedup": graph["env_steps_per_s"] / eager["env_steps_per_s"],
                "graph_profile_s_per_iteration": graph["profile_s_per_iteration"],
                "graph_mean_reward": graph["mean_reward"],
            }

        graphs = bench_graphs.guarded(measure)
        check = bench_graphs.guarded(
            lambda: bench_graphs.check(args, lambda extra: _task_config(args, extra))
        )
        graphs["graph_check"] = check
    return {
        **_header(args, "train"),
        "iterations": args.iterations,
        **eager,
        **graphs,
        "gpu_memory_used_gb": _gpu_memory_used_gb(args.device),
    }


def bench_all(args: argparse.Namespace) -> dict[str, Any]:
    """Physics, env and train in one process on the same model and env count, with the ratios."""
    physics = bench_physics(args)
    env = _make_env(args)
    env_result = bench_env(args, env)
    train = bench_train(args, env)
    peak = [r["gpu_memory_used_gb"] for r in (physics, env_result, train) if r["gpu_memory_used_gb"]]
    physics_rate = physics["env_steps_per_s"]
    graphs: dict[str, Any] = {"graphs": train.get("graphs") or env_result.get("graphs")}
    if "graph_env_steps_per_s" in env_result:
        graphs["graph_env_env_steps_per_s"] = env_result["graph_env_steps_per_s"]
        graphs["graph_env_over_physics"] = env_result["graph_env_steps_per_s"] / physics_rate
        graphs["graph_env_speedup"] = env_result["graph_speedup"]
    if "graph_env_steps_per_s" in train:
        graphs["graph_train_env_steps_per_s"] = train["graph_env_steps_per_s"]
        graphs["graph_train_over_physics"] = train["graph_env_steps_per_s"] / physics_rate
        graphs["graph_train_speedup"] = train["graph_speedup"]
        graphs["graph_train_profile_s_per_iteration"] = train["graph_profile_s_per_iteration"]
    errors = {
        f"{name}_graphs_error": r["graphs_error"]
        for name, r in (("env", env_result), ("train", train))
        if "graphs_error" in r
    }
    graphs |= errors
    if "graph_check" in train:
        graphs["graph_check"] = train["graph_check"]
    return {
        **_header(args, "all"),
        "physics_env_steps_per_s": physics_rate,
        "env_env_steps_per_s": env_result["env_steps_per_s"],
        "train_env_steps_per_s": train["env_steps_per_s"],
        "env_steps_per_s": train["env_steps_per_s"],
        "env_over_physics": env_result["env_steps_per_s"] / physics_rate,
        "train_over_physics": train["env_steps_per_s"] / physics_rate,
        **graphs,
        "peak_gpu_memory_used_gb": max(peak) if peak else None,
        "env_profile_ms_per_step": env_result["profile_ms_per_step"],
        "train_profile_s_per_iteration": train["profile_s_per_iteration"],
        "obs_dims": env_result["obs_dims"],
        "base_height_mean": physics["base_height_mean"],
    }


def bench_pair(args: argparse.Namespace) -> dict[str, Any]:
    """The graphs' learning against eager learning: ``--warmup-iterations`` + ``--iterations`` PPO
    iterations of the task ``--eager-runs`` times eagerly (``eager_1`` ...: the run-to-run spread) and once
    with both graph settings (``graphs``, CUDA only) in one process, each on a fresh env from the same seed,
    then :func:`~legged_thermal.bench_graphs.pair_verdict` over their rewards and tracking errors.
    ``graph_speedup`` is the graph run's env steps per second over the eager runs' mean."""
    import gc

    plan = [(f"eager_{i}", False) for i in range(1, args.eager_runs + 1)]
    if bench_graphs.graphs_wanted(args):
        plan.append(("graphs", True))
    runs: dict[str, dict[str, Any]] = {}
    for name, graphs in plan:
        env = _make_env(args)
        runs[name] = _train_run(args, env, graphs=graphs)
        del env
        gc.collect()
    rates = {name: run["env_steps_per_s"] for name, run in runs.items()}
    eager_rate = sum(rate for name, rate in rates.items() if name != "graphs") / args.eager_runs
    return {
        **_header(args, "pair"),
        "iterations": args.warmup_iterations + args.iterations,
        "graphs": None if "graphs" in runs else bench_graphs.CPU_NOTE,
        "env_steps_per_s": rates,
        "graph_speedup": rates["graphs"] / eager_rate if "graphs" in rates else None,
        "verdict": bench_graphs.pair_verdict({name: run["per_iteration"] for name, run in runs.items()}),
        "per_iteration": {name: run["per_iteration"] for name, run in runs.items()},
        "gpu_memory_used_gb": _gpu_memory_used_gb(args.device),
    }


MODES: dict[str, Callable[[argparse.Namespace], dict[str, Any]]] = {
    "physics": bench_physics,
    "env": bench_env,
    "train": bench_train,
    "all": bench_all,
    "pair": bench_pair,
}


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="python -m legged_thermal.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--mode", choices=sorted(MODES), default="physics", help="what to measure")
    parser.add_argument(
        "--device", type=device_name, help="cpu, cuda or cuda:N (default: cuda when present, else cpu)"
    )
    parser.add_argument("--num-envs", type=positive_int, default=4096)
    parser.add_argument("--steps", type=positive_int, default=500, help="timed control steps")
    parser.add_argument(
        "--warmup", type=non_negative_int, default=20, help="untimed control steps after setup"
    )
    parser.add_argument("--task", default="a1_thermal", help="task whose config is used (every mode)")
    parser.add_argument("--terrain", choices=("plane", "heightfield"), help="override the task's terrain")
    parser.add_argument(
        "--iterations", type=positive_int, default=10, help="train mode: timed PPO iterations"
    )
    parser.add_argument(
        "--warmup-iterations", type=non_negative_int, default=2, help="train mode: untimed iterations"
    )
    parser.add_argument(
        "--eager-runs",
        type=int_at_least(2),  # one eager run has no spread to judge the graph run by
        default=3,
        help="pair mode: eager runs beside the graph run (>= 2)",
    )
    parser.add_argument("--profile", action="store_true", help="env mode: time the parts of a step")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    parser.add_argument("--out", help="also write the JSON result to this file")
    parser.add_argument("--noise", type=finite_float, default=0.2, help="physics mode: target noise [rad]")
    parser.add_argument("--no-graph", action="store_true", help="disable the simulator's CUDA graph")
    parser.add_argument(
        "--eager-only", action="store_true", help="skip the graph settings (env.graph_step, graph_update)"
    )
    parser.add_argument(
        "--check-envs", type=positive_int, default=256, help="train/all on CUDA: envs of the graph check"
    )
    parser.add_argument("--seed", type=int, default=0)
    return parser


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = build_parser().parse_args(argv)
    args.device = args.device or default_device()
    result = MODES[args.mode](args)
    sys.stdout.flush()
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=2)
    print(json.dumps(result))
    check = result.get("graph_check")
    if isinstance(check, dict) and not check.get("passed", False):
        reason = check.get("graphs_error") or f"over the tolerances: {', '.join(check['failed'])}"
        raise SystemExit(f"bench: graph_check failed ({reason}); the figures above are written")
    return result


if __name__ == "__main__":
    raise SystemExit(run_main(main))
