"""The CUDA graphs on a GPU (skipped without one): a real capture and replay of the rollout and of the
PPO + HIO update against the eager code from the same state, within the bench's ``CHECK_TOLERANCES`` (the
rollout against the spread of two eager rollouts); the same after reset-mode draws and interval terms fire
amid the replays; training with both graphs on; and the training ground without runaways.

Run on a card with ``python -m pytest tests/test_gpu.py -v -s`` (``-s`` prints each check's differences).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
from pathlib import Path
from typing import Any

import pytest
import torch

from legged_thermal.bench_graphs import CHECK_TOLERANCES, GRAPH_SETTINGS, check
from legged_thermal.config import build
from legged_thermal.envs.config import TaskConfig
from legged_thermal.envs.tasks import TASKS

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")

TIME_OUTS = "env.episode_length_s=0.3"  # 15 steps: time-outs, and so reset-mode draws, in a 24-step rollout
PAYLOAD_INTERVAL = "randomisation.payload_mass.interval_s=0.1"  # an interval term due every 5 steps
FRICTION_INTERVAL = "randomisation.joint_friction.interval_s=0.1"  # refreshes the solver's model amid replays
EVENTS = (TIME_OUTS, PAYLOAD_INTERVAL, FRICTION_INTERVAL)


def _task_config(*overrides: str) -> TaskConfig:
    return build(TaskConfig, TASKS.get("a1_thermal").files(), ["seed=1", *overrides])


def _check(*overrides: str, envs: int = 256) -> dict[str, Any]:
    args = argparse.Namespace(check_envs=envs, device="cuda", seed=1)
    result = check(args, lambda extra: _task_config(*overrides, *extra))
    print(json.dumps({k: v for k, v in result.items() if k != "tolerances"}))
    return result


def test_captured_rollout_and_update_match_eager() -> None:
    result = _check()
    assert result["tolerances"] == CHECK_TOLERANCES
    for key, bound in CHECK_TOLERANCES.items():
        assert result[key] <= bound, f"{key} = {result[key]:.3g} > {bound:g}"
    assert result["passed"]


@pytest.mark.parametrize(
    "events",
    [(TIME_OUTS,), (PAYLOAD_INTERVAL,), (FRICTION_INTERVAL,), EVENTS],
    ids=["time-outs", "payload-interval", "friction-interval", "all"],
)
def test_capture_with_resets_and_interval_terms_matches_eager(events: tuple[str, ...]) -> None:
    """Each event amid the replays alone (which one a capture gets wrong), then all of them."""
    result = _check(*events)
    for key, bound in CHECK_TOLERANCES.items():
        assert result[key] <= bound, f"{key} = {result[key]:.3g} > {bound:g}"


def test_training_with_both_graphs_learns(tmp_path: Path) -> None:
    """Three iterations as the task trains with both graph settings: finite losses, weights that moved."""
    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.learning.runner import make_runner

    quiet = ('train.runner.console="quiet"', 'train.runner.logger="tensorboard"')
    cfg = _task_config("env.num_envs=512", *quiet, *GRAPH_SETTINGS, *EVENTS)
    env = A1ThermalEnv(cfg, device="cuda")
    stats: list[dict[str, float]] = []
    with contextlib.redirect_stdout(io.StringIO()):
        runner = make_runner(env, cfg.train, tmp_path, on_iteration=lambda it, s: stats.append(s))
    before = [p.detach().clone() for p in runner.alg.actor.parameters()]
    runner.learn(3, init_at_random_ep_len=True)
    after = [p.detach() for p in runner.alg.actor.parameters()]
    assert len(stats) == 3
    losses = {k: v for k, v in stats[-1].items() if k.startswith("Loss/")}
    assert losses and all(math.isfinite(v) for v in losses.values()), losses
    assert all(torch.isfinite(p).all() for p in after)
    assert max(float((p - q).abs().max()) for p, q in zip(after, before, strict=True)) > 0


def test_graph_capture_replays_a_toy_step_as_it_runs_eagerly() -> None:
    """The graphs' life cycle on the card, with a toy step of two pieces and an eager kernel between them:
    warm-up, one capture, replays, an eager step amid them, a capture again after invalidation with another
    input shape. Every step's outputs are the eager math of its inputs (written in place between steps); the
    replays hand out the capture's tensors, after the eager step too; a registered generator draws anew at
    every replay."""
    from legged_thermal.learning.graph_capture import WARMUP_STEPS, GraphCapture

    generator = torch.Generator("cuda").manual_seed(0)
    graphs = GraphCapture("cuda", generators=[generator])
    inputs = {"x": torch.zeros(64, device="cuda")}
    offset = torch.zeros((), device="cuda")

    def body(piece: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        doubled = piece(lambda: inputs["x"].sin() * 2)
        offset.add_(1.0)  # the host's work between the pieces, at every step
        total, noise = piece(lambda: (doubled + offset, torch.rand(64, device="cuda", generator=generator)))
        return doubled, total, noise

    def check(outputs: tuple[torch.Tensor, ...]) -> None:
        doubled, total, _ = outputs
        torch.testing.assert_close(doubled, inputs["x"].sin() * 2)
        torch.testing.assert_close(total, inputs["x"].sin() * 2 + offset)

    steps = []
    for step in range(WARMUP_STEPS + 4):
        inputs["x"].copy_(torch.linspace(-3.0, 3.0, 64, device="cuda") * (step + 1))
        run = graphs.eager if step == WARMUP_STEPS + 2 else graphs.run
        steps.append(run(body))
        check(steps[-1])
        steps[-1] = tuple(t.clone() for t in steps[-1]), steps[-1]
    assert graphs.captured() and len(graphs.graphs[None]) == 2
    captured = steps[WARMUP_STEPS][1]
    for step in (WARMUP_STEPS + 1, WARMUP_STEPS + 3):  # the replays, before and after the eager step
        assert all(t is c for t, c in zip(steps[step][1], captured, strict=True))
    assert all(t is not c for t, c in zip(steps[WARMUP_STEPS + 2][1], captured, strict=True))
    noises = [values[2] for values, _ in steps[WARMUP_STEPS:]]
    assert all(not torch.equal(a, b) for i, a in enumerate(noises) for b in noises[i + 1 :])

    graphs.invalidate()
    inputs["x"] = torch.rand(64, device="cuda")[:32] * 5  # another shape: a new capture
    for _ in range(WARMUP_STEPS + 2):
        inputs["x"].mul_(-1.0)
        outputs = graphs.run(body)
        check(outputs)
    assert outputs[0].shape == (32,) and graphs.captured() and outputs[0] is not captured[0]


def test_the_pair_trains_with_graphs_beside_three_eager_runs() -> None:
    """``bench --mode pair`` on a card: a graph run beside the default three eager ones, its speed-up and a
    prediction interval over every compared figure that the graph run is judged by (the learning's check at
    scale is the bench's 100-iteration run; a correct graph run fails a key 5 % of the time, so ``passed``
    is not asserted here)."""
    from legged_thermal.bench import main
    from legged_thermal.bench_graphs import PAIR_KEYS

    with contextlib.redirect_stdout(io.StringIO()):
        result = main(["--mode", "pair", "--device", "cuda", "--num-envs", "256", "--iterations", "3"])
    assert set(result["per_iteration"]) == {"eager_1", "eager_2", "eager_3", "graphs"}
    assert all(len(run[PAIR_KEYS[1]]) == 5 for run in result["per_iteration"].values())  # 2 warm-up + 3
    assert result["graph_speedup"] is not None and result["graph_speedup"] > 0.0
    verdict = result["verdict"]
    assert set(verdict["metrics"]) == set(PAIR_KEYS) and verdict["eager_runs"] == 3
    error = verdict["metrics"][PAIR_KEYS[1]]  # logged every iteration, so every run has a tail
    assert error["sd"] > 0.0  # the card's atomics: eager runs from one seed differ
    assert error["low"] < error["mean"] < error["high"]
    assert error["within"] == (error["low"] <= error["tails"]["graphs"] <= error["high"])


def test_the_training_ground_holds_8192_robots_without_runaways() -> None:
    """The task's compact grid on the card (docs/RESULTS.md, "Robots that run away"): no robot put back in
    100 noisy steps at the full randomisation range, where the 2 m grid put back some in every step, and
    fewer than one trunk per step past 3 m/s (robots falling under the strongest pushes)."""
    from legged_thermal.eval.runaways import main

    argv = ["--device", "cuda", "--num-envs", "8192", "--steps", "100", "--events", "5"]
    result = main(argv)
    assert result["put_back"]["robots"] == 0, result["events"]
    assert result["fast"]["per_step"] < 1.0, result["events"]
    spread = main([*argv, "--set", "sim.env_spacing=2.0", "--set", "sim.terrain_wrap=false"])
    assert spread["put_back"]["robots"] > 0  # the cause is still the spread: the test can tell
