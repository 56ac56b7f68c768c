"""Robots whose physics runs away in the training env: how many, how fast, and what they have in common.

    python -m legged_thermal.eval.runaways --policy a1_thermal --device cuda --num-envs 8192 --steps 1000

A training run logs how many robots per step the simulator put back (``sim/nonfinite_resets``: a
non-finite state, or a trunk faster than ``sim.runaway_lin_speed``, :mod:`legged_thermal.sim.nonfinite`)
and the fastest trunk of each step (``tracking/max_base_speed_mps``), but not which robots they were. This
tool walks an exported policy in its task's training env, with the task's terrain and every randomisation
term at its full range (the end of ``env.randomisation_ramp_steps``), each env on its own draw, episodes
started at random points as training starts them, and the policy's actions with Gaussian noise of
``--action-std`` (exploration: seed 1 of ``a1_thermal`` ended its training at a mean std of 0.34).
``--set KEY=VALUE`` changes the task's config, e.g. ``--set randomisation.joint_armature.enabled=false``
to see whether a term is the cause.

Per step it counts the robots put back and the robots whose trunk is faster than ``--fast`` m/s (not put
back); per event (a robot put back, or crossing ``--fast`` in an episode) it keeps the robot's features:
the age of its episode, its trunk speed at the step before and its height over the spawn point, its
distance from its spawn point and from the centre of the ground and whether it is off the heightfield's
tile, its tilt, its command, and the mean magnitude of each randomisation term it holds (for a robot put
back, as it was at the end of the step before: the step's own state is the one it was put back in). The
result gives, per feature, its mean over the robots put back, over the fast ones and over all robots
(every step), the put-backs of each step, and the first ``--events`` events in full; means without events
are null.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from legged_thermal.cli import (
    ArgumentParser,
    device_name,
    non_negative_float,
    non_negative_int,
    policy_path,
    positive_float,
    positive_int,
    run_main,
)
from legged_thermal.sim.config import FAST_TRUNK_MPS

ACTION_STD = 0.34
"""Default exploration noise on the actions: the mean std seed 1 of ``a1_thermal`` ended its training with
(``Policy/mean_std`` of ``docs/results/train_logs/a1_thermal-s1-recipe2.mcap`` at commit 6968324)."""
GROUPS = ("put_back", "fast", "all")


def full_range_env(
    task: str, num_envs: int, device: str, backend: str, seed: int, overrides: list[str]
) -> Any:
    """The training env of ``task`` with every randomisation term at its full range, each env on its own
    draw (startup, interval and reset terms drawn again for all), tracked per env
    (:meth:`RandomisationManager.track`), and episodes at random points of their length."""
    import torch

    from legged_thermal.config import build
    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.envs.tasks import TASKS

    cfg = build(TaskConfig, TASKS.get(task).files(), [f"env.num_envs={num_envs}", f"seed={seed}", *overrides])
    env = A1ThermalEnv(cfg, device=device, backend=backend)
    env.common_step_counter = max(cfg.env.randomisation_ramp_steps, 1)  # the clocks keep the full ranges
    env.randomisation.set_curriculum(1.0)  # for the draws below, before the first step's clocks
    env.randomisation.track()
    env.randomisation.apply("startup", env, env.all_envs)
    env.reset_envs(env.all_envs)
    generator = torch.Generator(device=env.device).manual_seed(seed)
    env.episode_length_buf[:] = torch.randint(
        0, int(env.max_episode_length), (env.num_envs,), generator=generator, device=env.device
    )
    return env


def robot_features(env: Any, speed_before: Any) -> dict[str, Any]:
    """(N,) tensors of each robot's features after the simulator's step (see the module docstring)."""
    import torch

    sim = env.sim
    offset = sim.base_pos[:, :2] - sim.env_origins[:, :2]
    features = {
        "episode_age_s": env.episode_length_buf.float() * env.dt,
        "speed_before_mps": speed_before,
        "height_m": sim.base_pos[:, 2] - sim.env_origins[:, 2],
        "distance_from_spawn_m": torch.linalg.vector_norm(offset, dim=1),
        "distance_from_centre_m": torch.linalg.vector_norm(sim.base_pos[:, :2], dim=1),
        "tilt_cos": -sim.projected_gravity_b[:, 2],
        "command_speed_mps": torch.linalg.vector_norm(env.commands[:, :2], dim=1),
        "command_yaw_rate": env.commands[:, 2].abs(),
    }
    terrain = sim.terrain
    if terrain is not None:
        xy = sim.base_pos[:, :2].abs()
        features["off_tile"] = ((xy[:, 0] > terrain.half_x) | (xy[:, 1] > terrain.half_y)).float()
    for name, samples in (env.randomisation.in_effect or {}).items():
        features[f"randomisation/{name}"] = samples.float().reshape(env.num_envs, -1).abs().mean(dim=1)
    return features


def survey(
    env: Any, policy: Any, steps: int, action_std: float, fast: float, max_events: int, seed: int
) -> dict[str, Any]:
    """Step ``policy`` (with noise) in ``env`` for ``steps`` control steps; the counts, the feature means
    and the first ``max_events`` events (see the module docstring)."""
    import torch

    generator = torch.Generator(device=env.device).manual_seed(seed)
    n = env.num_envs
    speed = torch.zeros(n, device=env.device)
    was_fast = torch.zeros(n, dtype=torch.bool, device=env.device)
    sums: dict[str, dict[str, Any]] = {group: {} for group in GROUPS}
    counts = dict.fromkeys(GROUPS, 0)
    fast_robot_steps, max_speed, events = 0, 0.0, []
    previous: dict[str, Any] | None = None
    per_step: list[int] = []
    with torch.inference_mode():
        obs = env.get_observations()
        for step in range(steps):
            actions = policy(obs["policy"])
            actions = actions + action_std * torch.randn(
                actions.shape, generator=generator, device=env.device
            )
            env.apply_actions(actions)
            env.sim.step(env.joint_targets)
            physics = env.read_physics()
            put_back = physics[2]
            now = torch.linalg.vector_norm(env.sim.base_lin_vel_w, dim=1)
            over = (now > fast) & ~put_back
            crossing = over & ~was_fast
            features = robot_features(env, speed)
            before = features if previous is None else previous  # a put-back robot's state is the reset one
            for group, mask, values in (
                ("put_back", put_back, before),
                ("fast", crossing, features),
                ("all", None, features),
            ):
                for key, value in values.items():
                    total = value.sum() if mask is None else value[mask].sum()
                    sums[group][key] = sums[group].get(key, 0.0) + total
            picked = int(put_back.sum()), int(crossing.sum())
            per_step.append(picked[0])
            counts["put_back"] += picked[0]
            counts["fast"] += picked[1]
            counts["all"] += n
            fast_robot_steps += int(over.sum())
            max_speed = max(max_speed, float(now.masked_fill(put_back, 0.0).max()))
            for kind, mask, values in (("put_back", put_back, before), ("fast", crossing, features)):
                for i in mask.nonzero().flatten().tolist()[: max(max_events - len(events), 0)]:
                    row = {key: round(float(value[i]), 4) for key, value in values.items()}
                    events.append({"step": step, "robot": i, "kind": kind, **row})
            env.advance_clocks()
            obs, _, dones, _ = env.finish_step(physics)  # the robots put back are among the done ones
            was_fast = (was_fast | over) & ~dones
            speed = torch.where(dones, 0.0, now)
            previous = {key: value.clone() for key, value in robot_features(env, speed).items()}
    env_steps = counts["all"]
    means = {
        key: {
            group: round(float(sums[group][key]) / counts[group], 4) if counts[group] else None
            for group in GROUPS
        }
        for key in sums["all"]
    }
    return {
        "env_steps": env_steps,
        "put_back": {
            "robots": counts["put_back"],
            "per_step": round(counts["put_back"] / steps, 4),
            "each_step": per_step,
        },
        "fast": {
            "threshold_mps": fast,
            "crossings": counts["fast"],
            "robot_steps": fast_robot_steps,
            "per_step": round(fast_robot_steps / steps, 4),
            "max_speed_mps": round(max_speed, 3),
        },
        "features": means,
        "events": events,
    }


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--policy", help="a shipped policy's name or an exported policy.pt (default a1_thermal)"
    )
    parser.add_argument("--device", type=device_name, help="cpu, cuda or cuda:N (default: cuda when present)")
    parser.add_argument("--backend", choices=("newton", "mujoco"), default="newton", help="the simulator")
    parser.add_argument("--num-envs", type=positive_int, help="robots (default 8192 on a GPU, 64 on the CPU)")
    parser.add_argument("--steps", type=positive_int, default=1000, help="control steps (50 per second)")
    parser.add_argument(
        "--action-std", type=non_negative_float, default=ACTION_STD, help="noise on the actions [-]"
    )
    parser.add_argument("--fast", type=positive_float, default=FAST_TRUNK_MPS, help="trunk speed bound [m/s]")
    parser.add_argument("--events", type=non_negative_int, default=100, help="events kept in full")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", help="also write the JSON result to this file")
    return parser


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Command line (see the module docstring); prints a summary line and the JSON result."""
    import json

    from legged_thermal.device import default_device
    from legged_thermal.learning.export import load_exported_policy, read_policy_spec
    from legged_thermal.provenance import run_info

    args = build_parser().parse_args(argv)
    device = args.device or default_device()
    path = policy_path(args.policy or "a1_thermal")
    task = read_policy_spec(path)[1].get("task", "a1_thermal")
    num_envs = args.num_envs or (8192 if device.startswith("cuda") else 64)
    t0 = time.perf_counter()
    env = full_range_env(task, num_envs, device, args.backend, args.seed, args.set)
    policy, _ = load_exported_policy(path, env.policy_spec())
    result = survey(
        env, policy.to(env.device), args.steps, args.action_std, args.fast, args.events, args.seed
    )
    result = {
        "policy": str(path),
        "task": task,
        "num_envs": num_envs,
        "steps": args.steps,
        "action_std": args.action_std,
        "overrides": args.set,
        "backend": args.backend,
        **result,
        "wall_s": round(time.perf_counter() - t0, 1),
        "run_info": run_info(device, args.seed),
    }
    print(
        f"runaways: {num_envs} robots x {args.steps} steps: {result['put_back']['robots']} put back "
        f"({result['put_back']['per_step']} per step), {result['fast']['crossings']} crossed "
        f"{args.fast} m/s ({result['fast']['per_step']} robots per step over it, fastest "
        f"{result['fast']['max_speed_mps']} m/s)"
    )
    text = json.dumps(result)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    print(text)
    return result


if __name__ == "__main__":
    raise SystemExit(run_main(main))
