"""The graph check's per-step comparison on hand-made storage (the check itself runs on a card:
``tests/test_gpu.py``)."""

from __future__ import annotations

import math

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


def test_the_pair_verdict_asks_the_graph_run_to_lie_within_the_eager_spread() -> None:
    from legged_thermal.bench_graphs import PAIR_WINDOW, pair_verdict

    early = [100.0] * 5  # before the window: not compared
    runs = {
        "eager": {"Train/mean_reward": early + [10.0] * PAIR_WINDOW, "tracking/lin_vel_xy_error": [0.20]},
        "eager_again": {"Train/mean_reward": [12.0] * PAIR_WINDOW, "tracking/lin_vel_xy_error": [0.22]},
        "graphs": {"Train/mean_reward": [13.9] * PAIR_WINDOW, "tracking/lin_vel_xy_error": [None, 0.17]},
    }
    verdict = pair_verdict(runs)
    reward = verdict["metrics"]["Train/mean_reward"]
    # spread 2: 10-12 widened to 8-14 holds 13.9; the error's 0.20-0.22 widened to 0.18-0.24 not 0.17
    assert reward["spread"] == 2.0 and reward["within_spread"] is True
    assert verdict["metrics"]["tracking/lin_vel_xy_error"]["within_spread"] is False
    assert verdict["passed"] is False
    del runs["graphs"]
    assert pair_verdict(runs)["passed"] is None


def test_the_pair_on_the_cpu_trains_twice_alike_and_skips_the_graphs() -> None:
    """``bench --mode pair`` on the CPU: two eager runs from the same seed, bit for bit the same; no graph
    run, so no verdict."""
    from legged_thermal.bench import main

    result = main(
        [
            "--mode",
            "pair",
            "--device",
            "cpu",
            "--num-envs",
            "2",
            "--iterations",
            "2",
            "--warmup-iterations",
            "0",
        ]
    )
    eager, again = result["per_iteration"]["eager"], result["per_iteration"]["eager_again"]
    assert len(eager["tracking/lin_vel_xy_error"]) == 2 and eager == again
    first, second = eager["Train/mean_reward"]
    assert first is None  # no episode ended in the first 24 steps: no mean, not 0
    assert second is None or math.isfinite(second)
    assert "graphs" not in result["per_iteration"] and result["verdict"]["passed"] is None
    assert result["graph_speedup"] is None and result["graphs"].startswith("skipped")
