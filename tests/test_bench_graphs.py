"""The graph check's per-step comparison on hand-made storage (the check itself runs on a card:
``tests/test_gpu.py``)."""

from __future__ import annotations

import math

import pytest
import torch

from legged_thermal.bench_graphs import fields_apart, per_env_differences, relative_departure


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


def test_the_update_is_judged_by_its_departure_relative_to_how_far_it_moved() -> None:
    before = [torch.zeros(2), torch.zeros(1, 1)]
    reference = [torch.tensor([3.0, 0.0]), torch.tensor([[4.0]])]  # moved 5
    other = [torch.tensor([3.0, 0.3]), torch.tensor([[3.6]])]  # 0.5 from the reference
    assert relative_departure(before, reference, other) == pytest.approx(0.1)
    assert relative_departure(before, reference, reference) == 0.0
    assert relative_departure(before, before, before) == 0.0
    assert relative_departure(before, before, other) == math.inf
    with pytest.raises(ValueError):  # a model with another number of tensors
        relative_departure(before, reference, other[:1])


def test_the_check_runs_on_the_cpu_and_finds_no_difference() -> None:
    """On the CPU the graph code runs eagerly: the rollouts bit for bit (no spread, no difference), the check
    passes."""
    import argparse

    from legged_thermal.bench_graphs import check
    from legged_thermal.config import build
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.envs.tasks import TASKS

    def task_config(extra: list[str]) -> TaskConfig:
        return build(TaskConfig, TASKS.get("a1_thermal").files(), ["seed=1", *extra])

    result = check(argparse.Namespace(check_envs=2, device="cpu", seed=1), task_config)
    assert result["passed"] and result["rollout_over_spread"] == 0.0
    # The graph update's eager CPU path keeps its learning rate and Adam's step on tensors: rounding apart.
    assert 0.0 <= result["update_weights_rel_diff"] < 1e-4
    assert all(value == 0.0 for value in result["fields_apart_at_worst_step"].values())
    assert len(result["graph_per_step"]) == len(result["spread_per_step"]) > 0


def test_the_pair_verdict_is_a_95_percent_prediction_interval_of_the_eager_runs() -> None:
    from legged_thermal.bench_graphs import PAIR_LEVEL, PAIR_WINDOW, pair_verdict

    # Student's t with 2 degrees of freedom in closed form: (2p - 1) / sqrt(2p(1 - p)), p = 0.975
    p = (1.0 + PAIR_LEVEL) / 2.0
    half_width = (2.0 * p - 1.0) / math.sqrt(2.0 * p * (1.0 - p)) * math.sqrt(1.0 + 1.0 / 3.0)  # 4.9683
    early = [100.0] * 5  # before the window: not compared
    runs = {
        "eager_1": {"Train/mean_reward": early + [1.0] * PAIR_WINDOW, "tracking/lin_vel_xy_error": [0.2]},
        "eager_2": {"Train/mean_reward": [2.0], "tracking/lin_vel_xy_error": [None, 0.3]},
        "eager_3": {"Train/mean_reward": [3.0], "tracking/lin_vel_xy_error": [0.4, math.nan]},
        "graphs": {"Train/mean_reward": [2.0 + 4.96], "tracking/lin_vel_xy_error": [0.3 - 0.4968]},
    }
    verdict = pair_verdict(runs)
    reward, error = (verdict["metrics"][key] for key in ("Train/mean_reward", "tracking/lin_vel_xy_error"))
    assert reward["tails"] == {"eager_1": 1.0, "eager_2": 2.0, "eager_3": 3.0, "graphs": 6.96}
    assert reward["mean"] == 2.0 and reward["sd"] == 1.0
    assert math.isclose(reward["half_width"], half_width, rel_tol=1e-12)
    assert math.isclose(reward["high"], 2.0 + half_width) and math.isclose(reward["low"], 2.0 - half_width)
    assert reward["within"] is True  # 4.96 from the mean, inside 4.9683
    assert math.isclose(error["half_width"], 0.1 * half_width) and error["within"] is True  # 0.4968 < 0.49683
    assert verdict["passed"] is True and verdict["eager_runs"] == 3
    runs["graphs"]["Train/mean_reward"] = [2.0 - 4.97]  # just outside
    assert pair_verdict(runs)["metrics"]["Train/mean_reward"]["within"] is False
    assert pair_verdict(runs)["passed"] is False


def test_the_pair_verdict_is_null_without_every_figure_or_two_eager_runs() -> None:
    from legged_thermal.bench_graphs import pair_verdict

    def run(reward: float | None) -> dict[str, list[float | None]]:
        return {"Train/mean_reward": [reward], "tracking/lin_vel_xy_error": [0.2]}

    runs = {"eager_1": run(1.0), "eager_2": run(None), "eager_3": run(3.0), "graphs": run(2.0)}
    verdict = pair_verdict(runs)
    assert verdict["metrics"]["Train/mean_reward"]["within"] is None and verdict["passed"] is None
    assert verdict["metrics"]["tracking/lin_vel_xy_error"]["within"] is True  # sd 0, on the mean
    runs["eager_2"] = run(math.inf)
    assert pair_verdict(runs)["passed"] is None
    no_graphs = pair_verdict({"eager_1": run(1.0), "eager_2": run(3.0)})
    assert no_graphs["passed"] is None and no_graphs["metrics"]["Train/mean_reward"]["sd"] == math.sqrt(2.0)
    one_eager = pair_verdict({"eager_1": run(1.0), "graphs": run(1.0)})
    assert one_eager["passed"] is None and one_eager["metrics"]["Train/mean_reward"]["half_width"] is None


def test_the_pair_verdict_rejects_about_5_percent_of_runs_alike() -> None:
    """Four runs from one distribution, three as eager and one as graphs: each key fails 5 % of the time."""
    import numpy as np

    from legged_thermal.bench_graphs import PAIR_KEYS, PAIR_LEVEL, pair_verdict

    rng = np.random.default_rng(0)
    trials, names = 2000, ("eager_1", "eager_2", "eager_3", "graphs")
    draws = rng.normal(20.0, 0.5, size=(trials, len(names), len(PAIR_KEYS)))
    rejected = 0
    for trial in draws:
        runs = {
            name: {key: [float(x)] for key, x in zip(PAIR_KEYS, row, strict=True)}
            for name, row in zip(names, trial, strict=True)
        }
        verdict = pair_verdict(runs)
        rejected += sum(not verdict["metrics"][key]["within"] for key in PAIR_KEYS)
    rate = rejected / (trials * len(PAIR_KEYS))  # its standard error is 0.0034
    assert abs(rate - (1.0 - PAIR_LEVEL)) < 0.02, rate


def test_the_pair_wants_at_least_two_eager_runs(capsys: pytest.CaptureFixture[str]) -> None:
    from legged_thermal.bench import main

    with pytest.raises(SystemExit) as exit_:
        main(["--mode", "pair", "--eager-runs", "1"])
    assert exit_.value.code == 2
    assert (
        capsys.readouterr()
        .err.strip()
        .endswith("--eager-runs: expected an integer >= 2, got '1' (see --help)")
    )


def test_the_pair_on_the_cpu_trains_twice_alike_and_skips_the_graphs() -> None:
    """``bench --mode pair --eager-runs 2`` on the CPU: two eager runs from the same seed, bit for bit the
    same; no graph run, so no verdict."""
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
            "--eager-runs",
            "2",
        ]
    )
    eager, again = result["per_iteration"]["eager_1"], result["per_iteration"]["eager_2"]
    assert len(eager["tracking/lin_vel_xy_error"]) == 2 and eager == again
    first, second = eager["Train/mean_reward"]
    assert first is None  # no episode ended in the first 24 steps: no mean, not 0
    assert second is None or math.isfinite(second)
    assert set(result["per_iteration"]) == {"eager_1", "eager_2"} and result["verdict"]["passed"] is None
    assert result["verdict"]["metrics"]["tracking/lin_vel_xy_error"]["sd"] == 0.0  # bit for bit
    assert result["graph_speedup"] is None and result["graphs"].startswith("skipped")
