"""The same seed on the CPU trains the same policy: the first iterations of two runs are bit-identical
(docs/RELIABILITY.md says what differs on a GPU)."""

from __future__ import annotations

from pathlib import Path

import torch

from legged_thermal.config import build
from legged_thermal.envs.config import TaskConfig
from legged_thermal.envs.tasks import TASKS

TINY = [
    "env.num_envs=4", "train.runner.max_iterations=3", "train.runner.num_steps_per_env=8",
    "train.runner.console='quiet'", "train.ppo.num_learning_epochs=2", "train.ppo.num_mini_batches=2",
    "train.policy.actor_hidden_dims=[32]", "train.policy.critic_hidden_dims=[32]",
    "train.hio.encoder_hidden_dims=[16]",
]  # fmt: skip


def train_once(log_dir: Path, seed: int) -> tuple[dict, list[dict[str, float]]]:
    """The trained state and the logged scalars of each iteration of a tiny plain-MuJoCo run."""
    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.learning.runner import train

    cfg = build(TaskConfig, TASKS.get("a1_thermal").files(), [*TINY, f"seed={seed}"])
    env = A1ThermalEnv(cfg, device="cpu", backend="mujoco")
    scalars: list[dict[str, float]] = []
    result = train(
        env,
        cfg.train,
        log_dir,
        export_spec=env.policy_spec(),
        on_iteration=lambda it, values: scalars.append(values),
    )
    alg = result.runner.alg
    state = {
        "actor": alg.actor.state_dict(),
        "critic": alg.critic.state_dict(),
        "optimizer": alg.optimizer.state_dict()["state"],
        "encoder_optimizer": alg.encoder.optimizer.state_dict()["state"],
    }
    return state, [{k: v for k, v in s.items() if not k.startswith("Perf/")} for s in scalars]


def flat(state: dict, prefix: str = "") -> dict[str, torch.Tensor]:
    tensors = {}
    for key, value in state.items():
        if isinstance(value, dict):
            tensors |= flat(value, f"{prefix}{key}.")
        elif isinstance(value, torch.Tensor):
            tensors[f"{prefix}{key}"] = value
    return tensors


def test_same_seed_same_first_iterations(tmp_path: Path) -> None:
    first, first_scalars = train_once(tmp_path / "a", seed=3)
    second, second_scalars = train_once(tmp_path / "b", seed=3)
    other, _ = train_once(tmp_path / "c", seed=4)
    a, b, c = flat(first), flat(second), flat(other)
    assert a.keys() == b.keys() and len(a) > 10
    for name in a:
        assert torch.equal(a[name], b[name]), name
    assert first_scalars == second_scalars and len(first_scalars) == 3
    assert any(not torch.equal(a[name], c[name]) for name in a)  # the seed matters
