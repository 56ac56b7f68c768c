"""The graph check's per-step comparison on hand-made storage (the check itself runs on a card:
``tests/test_gpu.py``)."""

from __future__ import annotations

import torch

from legged_thermal.bench_graphs import fields_apart, per_env_differences


def test_per_env_takes_each_envs_largest_time_local_difference() -> None:
    steps, envs = 3, 2
    reference = {
        "obs/policy": torch.zeros(steps, envs, 5),
        "actions": torch.zeros(steps, envs, 12),
        "dones": torch.zeros(steps, envs, 1, dtype=torch.uint8),
        "returns": torch.zeros(steps, envs, 1),
        "advantages": torch.zeros(steps, envs, 1),
    }
    other = {k: v.clone() for k, v in reference.items()}
    other["obs/policy"][1, 0, 3] = -0.5
    other["actions"][1, 0, 7] = 0.25
    other["dones"][2, 1] = 1
    other["returns"] += 9.0  # depends on the whole rollout: left out
    other["advantages"] -= 9.0
    expected = torch.tensor([[0.0, 0.0], [0.5, 0.0], [0.0, 1.0]])
    assert torch.equal(per_env_differences(reference, other), expected)


def test_fields_apart_names_the_columns_most_envs_differ_in() -> None:
    steps, envs = 2, 10
    reference = {
        "obs/critic": torch.zeros(steps, envs, 6),
        "actions": torch.zeros(steps, envs, 12),
        "returns": torch.zeros(steps, envs, 1),
    }
    other = {k: v.clone() for k, v in reference.items()}
    other["obs/critic"][1, :, 4] = 2.0  # every env: a stale tensor
    other["actions"][1, 0, 3] = 7.0  # one env: chaos, below the 0.9 quantile over envs
    other["returns"] += 9.0  # depends on the whole rollout: left out
    found = fields_apart(reference, other, step=1, top=2)
    assert found == {"obs/critic[4]": 2.0, "actions[3]": 0.7}  # 0.9 quantile of nine 0s and a 7
    assert set(fields_apart(reference, other, step=0).values()) == {0.0}


def test_the_check_runs_on_the_cpu_and_finds_no_difference() -> None:
    """On the CPU the graph code runs eagerly and bit for bit: no spread, no difference, the check passes."""
    import argparse

    from legged_thermal.bench_graphs import check
    from legged_thermal.config import build
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.envs.tasks import TASKS

    def task_config(extra: list[str]) -> TaskConfig:
        return build(TaskConfig, TASKS.get("a1_thermal").files(), ["seed=1", *extra])

    result = check(argparse.Namespace(check_envs=2, device="cpu", seed=1), task_config)
    assert result["passed"] and result["rollout_over_spread"] == 0.0
    assert all(value == 0.0 for value in result["fields_apart_at_worst_step"].values())
    assert len(result["graph_per_step"]) == len(result["spread_per_step"]) > 0
