"""The training job behind ``train.py``: resolve the config, make the run folder and the env, run PPO."""

from __future__ import annotations

import argparse
import datetime
import functools
import json
from pathlib import Path

from legged_thermal.cli import warn
from legged_thermal.config import build, to_toml
from legged_thermal.config import replace as replace_config
from legged_thermal.device import default_device, rank, world_size
from legged_thermal.envs.config import TaskConfig
from legged_thermal.envs.tasks import PRESET_DIR, TASKS
from legged_thermal.errors import InputError
from legged_thermal.interrupts import interrupt_on_sigterm
from legged_thermal.sim import default_backend

CPU_NUM_ENVS = 64
"""Default env count on a CPU, where the task's thousands of envs would take minutes per iteration."""

CPU_MAX_MINUTES = 5.0
"""Wall-time budget of a CPU run that names neither ``--max-iterations`` nor ``train.runner.max_minutes``
[min]: a check of the setup, not a training (a walking policy takes tens of millions of env steps)."""

CPU_ENV_STEPS_PER_S = 1100.0
"""Training speed of plain MuJoCo on a 2-core CPU at 64 envs [env steps/s] (docs/BENCHMARKS.md, "CPU"), for
the estimate that a CPU run prints up front."""


def resolve_config(args: argparse.Namespace, device: str) -> TaskConfig:
    """The task's TOML files, then the ``--preset`` files in order, then ``--config`` files, then the flags
    and ``--set`` overrides."""
    overrides = [f'task="{args.task}"']
    if args.num_envs is not None:
        overrides.append(f"env.num_envs={args.num_envs}")
    elif device == "cpu":
        overrides.append(f"env.num_envs={CPU_NUM_ENVS}")
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    if args.max_iterations is not None:
        overrides.append(f"train.runner.max_iterations={args.max_iterations}")
    presets = [PRESET_DIR / f"{name}.toml" for name in args.preset]
    files = [*TASKS.get(args.task).files(), *presets, *args.config]
    cfg = build(TaskConfig, files, [*overrides, *args.set])
    if device == "cpu" and cpu_capped(args):
        budget = cfg.train.runner.max_minutes
        minutes = min(budget, CPU_MAX_MINUTES) if budget else CPU_MAX_MINUTES
        cfg = replace_config(cfg, [f"train.runner.max_minutes={minutes}"])  # no --set names it
    # One seed for env and learner (make_runner seeds torch with it); each torchrun rank gets seed + rank,
    # so that the ranks simulate other envs (rank 0's weights are broadcast to all).
    return replace_config(cfg, [f"seed={cfg.seed + rank()}"])


def cpu_capped(args: argparse.Namespace) -> bool:
    """Whether a CPU run gets the :data:`CPU_MAX_MINUTES` budget: it names no length of its own."""
    return args.max_iterations is None and not any(
        item.split("=", 1)[0].strip() == "train.runner.max_minutes" for item in args.set
    )


def cpu_notice(args: argparse.Namespace, cfg: TaskConfig, backend: str) -> str:
    """What a CPU run is and how long it takes, printed before it starts."""
    runner = cfg.train.runner
    steps_per_iteration = cfg.env.num_envs * runner.num_steps_per_env
    iterations = min(
        runner.max_iterations, round(runner.max_minutes * 60.0 * CPU_ENV_STEPS_PER_S / steps_per_iteration)
    )
    if cpu_capped(args):
        length = (
            f"stops after {runner.max_minutes:g} minutes (about {iterations} iterations at "
            f"{CPU_ENV_STEPS_PER_S:,.0f} env steps/s on 2 cores): a check of the setup, not a walking policy"
        )
    else:
        minutes = runner.max_iterations * steps_per_iteration / CPU_ENV_STEPS_PER_S / 60.0
        length = f"{runner.max_iterations} iterations, about {minutes:.1f} minutes on 2 cores"
        if runner.max_minutes:
            length += f", at most {runner.max_minutes:g}"
    return (
        f"train.py: a CPU run of {args.task}: {cfg.env.num_envs} envs on {backend}, {length}. The task's "
        f"policy needs a GPU: python train.py --task {args.task} on a CUDA machine (docs/RESULTS.md); "
        "longer here: --max-iterations N or --set train.runner.max_minutes=M"
    )


def run_dir_for(args: argparse.Namespace) -> Path:
    """``logs/<task>/<run-name>``; with ``--resume`` and no name, the task's latest run."""
    task_dir = Path(args.log_root) / args.task
    if args.run_name:
        return task_dir / args.run_name
    if args.resume:
        runs = sorted(p for p in task_dir.glob("*") if p.is_dir()) if task_dir.is_dir() else []
        if not runs:
            raise InputError(f"--resume: no runs of task '{args.task}' under {task_dir}")
        return max(runs, key=lambda p: p.stat().st_mtime)
    return task_dir / datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")


def print_terms(cfg: TaskConfig) -> None:
    """The active reward terms (key, weight) and randomisation terms (key, mode, range)."""
    import torch

    from legged_thermal.envs.randomisation import RandomisationManager
    from legged_thermal.rewards import RewardManager

    cpu = torch.device("cpu")
    print(RewardManager(cfg.rewards, 1, cfg.sim.control_dt, cpu).table())
    print(RandomisationManager(cfg.randomisation, cpu, cfg.seed, cfg.sim.control_dt).table())


def export_only(args: argparse.Namespace, cfg: TaskConfig, device: str) -> int:
    """Export ``--checkpoint``'s policy to ``exported/`` beside it (an env of one robot gives the spec)."""
    from legged_thermal.config import replace
    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.learning.export import export_policy
    from legged_thermal.learning.runner import make_runner

    if not args.checkpoint:
        print("train.py: error: --export-only needs --checkpoint PATH")
        return 2
    checkpoint = Path(args.checkpoint)
    env = A1ThermalEnv(replace(cfg, ["env.num_envs=1"]), device=device)
    runner = make_runner(env, cfg.train, None, device)
    runner.load(checkpoint)
    ranges = env.cfg.env.commands.ranges
    path = export_policy(
        runner.alg.get_policy(),
        env.policy_spec(),
        checkpoint.parent / "exported",
        command_ranges=ranges,
        mirror_averaged=cfg.train.policy.mirror_averaged_export,
    )
    print(f"exported {checkpoint} to {path} (+ policy.json)")
    return 0


def load_noted(path: Path) -> dict:
    """The checkpoint at ``path`` (on the CPU), after a one-line note if it was rebuilt from an export."""
    from legged_thermal.learning.checkpoint import load_checkpoint, rebuilt_note

    data = load_checkpoint(path, map_location="cpu")
    note = rebuilt_note(path, data)
    if note is not None:
        print(note)
    return data


def main(args: argparse.Namespace) -> int:
    """Train (or ``--dry-run``) the task of ``args``; returns the exit code.

    SIGTERM (a cluster's preemption, ``kill``) is handled like Ctrl-C: the last completed iteration is
    saved as a checkpoint and the MCAP log is finished before the process exits with code 130. A hard kill
    (SIGKILL, out of memory) loses at most the iterations since the last checkpoint: checkpoints are written
    atomically, and ``--resume`` takes the newest one that loads.

    Raises:
        InputError: A bad config value, a missing run or a corrupt checkpoint (train.py answers it with one
            line and exit status 2).
    """
    interrupt_on_sigterm()
    device = args.device or ("cpu" if args.backend == "mujoco" else default_device())
    cfg = resolve_config(args, device)
    if args.dry_run:
        print(to_toml(cfg))
        print_terms(cfg)
        return 0

    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.learning.checkpoint import curriculum_start, latest_complete_checkpoint
    from legged_thermal.learning.runner import train
    from legged_thermal.provenance import run_info
    from legged_thermal.telemetry import McapWriter

    if args.export_only:
        return export_only(args, cfg, device)
    init_from = Path(args.init_from) if args.init_from else None
    if init_from is not None and (args.resume or args.checkpoint):
        print(
            "train.py: error: --init-from starts a new run; it cannot be combined with --resume/--checkpoint"
        )
        return 2
    run_dir = run_dir_for(args)
    resume_from = Path(args.checkpoint) if args.checkpoint else None
    if args.resume and resume_from is None:
        resume_from = latest_complete_checkpoint(run_dir, on_skip=warn)
        if resume_from is None:
            print(f"train.py: error: --resume: no checkpoint model_*.pt in {run_dir}")
            return 2
    first_iteration = 0
    if resume_from is not None:  # loaded now for a clear error on a missing or corrupt file, before the env
        first_iteration = int(load_noted(resume_from)["iter"]) + 1
        print(f"resuming from {resume_from}")
    curriculum_iteration = first_iteration
    if init_from is not None:  # a new run (iteration 0) whose curricula go on where the checkpoint's were
        curriculum_iteration = curriculum_start(load_noted(init_from))
        print(f"starting from the networks of {init_from} (curricula at iteration {curriculum_iteration})")
    info = run_info(
        device,
        cfg.seed,
        task=args.task,
        num_envs=cfg.env.num_envs,
        world_size=world_size(),
        resumed_from=str(resume_from),
        init_from=str(init_from),
    )
    backend = args.backend or default_backend(device)
    if device == "cpu" and rank() == 0:
        print(cpu_notice(args, cfg, backend), flush=True)
    env = A1ThermalEnv(cfg, device=device, backend=backend)
    env.common_step_counter = curriculum_iteration * cfg.train.runner.num_steps_per_env  # curriculum goes on
    where = f"{info['device_name']} (rank {rank()} of {world_size()})"
    print(f"task {args.task}: {env.num_envs} envs on {where}, run folder {run_dir}")
    run = functools.partial(
        train,
        env,
        cfg.train,
        run_dir,
        resume_from=resume_from,
        init_from=init_from,
        export_spec=env.policy_spec(),
    )
    if rank() != 0:  # only rank 0 writes the run folder; rsl-rl logs and checkpoints on rank 0 only
        run()
        return 0
    # A resumed command keeps the earlier commands' records and adds its own beside them.
    suffix = "" if resume_from is None else f"_{datetime.datetime.now():%Y-%m-%d_%H-%M-%S}"
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / f"config{suffix}.toml").write_text(to_toml(cfg))
    (run_dir / f"run_info{suffix}.json").write_text(json.dumps(info, indent=2) + "\n")
    with McapWriter(run_dir / f"train{suffix}.mcap", metadata={"run_info": json.dumps(info)}) as log:
        run(on_iteration=lambda it, scalars: log.log_scalars("/train/scalars", float(it), scalars))
    print(f"done: checkpoints and exported/policy.pt in {run_dir}")
    return 0
