"""The bench's CUDA-graph settings: the env step and training with graphs, in the process that
measured them without, and a check that a captured step and update compute what the eager ones do (the
runner with both settings steps a :class:`~legged_thermal.learning.graph_rollout.GraphStepEnv` and updates
with :class:`~legged_thermal.learning.graph_update.GraphUpdateHIOPPO`).

:mod:`legged_thermal.bench` calls these on CUDA (``--mode env``, ``train`` and ``all``); on a CPU it reports
:data:`CPU_NOTE` instead. Heavy imports happen inside the functions, as in the bench.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import time
from collections.abc import Callable
from typing import Any

CPU_NOTE = "skipped: CUDA graphs need a GPU (on the CPU the graph code runs eagerly; see the tests)"
GRAPH_SETTINGS = ("env.graph_step=true", "train.ppo.graph_update=true")
"""The task overrides of the graph setting."""
CHECK_TOLERANCES = {
    "rollout_over_spread": 4.0,
    "update_weights_rel_diff": 1e-2,
    "update_losses_max_abs_diff": 1e-3,
}
"""Largest values the check allows. The rollout is judged against the GPU's own run-to-run spread, the
difference between two eager rollouts from the same state (contact forces are summed by atomics, so the
last bits differ and a contact that happens a rounding apart sends that env its own way): at every step, the
:data:`SPREAD_QUANTILE` over the envs of each env's largest difference (over every time-local storage
field) must stay within this factor of the spread's, :data:`SPREAD_FLOOR` added. A capture that froze a
random draw, read a stale tensor or skipped a reset moves most envs at once and is far above it. The update
runs on the same inputs, so its bounds are float32 rounding: the weights by how far the graph's update
lands from the eager one relative to how far the eager one moved them (:func:`relative_departure`). Their
largest single difference (``update_weights_max_abs_diff``, reported) is no bound: Adam divides by each
weight's gradient scale, so one weight whose gradient rounds near zero moves up to a learning rate apart
(2.8e-4 on an H100 with the mirror loss at 1.0, the losses 1e-6 apart: docs/BENCHMARKS.md)."""
SPREAD_QUANTILE = 0.9
"""The quantile over envs that the rollout is judged by: the largest difference is one chaotic env's."""
SPREAD_FLOOR = 1e-4
"""Added to the spread: two runs that agree to the last bit (the CPU) have no spread to scale."""
TIME_GLOBAL = ("returns", "advantages")
"""Storage fields that depend on the whole rollout (the returns, advantages normalised over the batch):
left out of the per-step comparison; the update compares what they lead to."""


PAIR_KEYS = ("Train/mean_reward", "tracking/lin_vel_xy_error")
"""What the eager/graphs pair compares: the learning, not the speed."""
PAIR_WINDOW = 10
"""The pair compares the mean of each run's last this many iterations."""
PAIR_LEVEL = 0.95
"""The level of the pair's prediction interval: a graph run that learns as the eager runs do fails a key
5 % of the time. A bound set by two eager runs' spread (within it, widened by it) failed 1/3 of such runs
per key: two runs cannot estimate a spread. Student's t widens the interval for the few runs behind it."""


def _tail_mean(logged: list[float | None]) -> float | None:
    """The mean of the finite values among the last :data:`PAIR_WINDOW` logged; None when there are none."""
    import numpy as np

    values = np.asarray([np.nan if v is None else v for v in logged[-PAIR_WINDOW:]], dtype=float)
    values = values[np.isfinite(values)]
    return float(values.mean()) if values.size else None


def pair_verdict(runs: dict[str, dict[str, list[float | None]]]) -> dict[str, Any]:
    """Whether the graph run learnt as the eager runs did, a test at :data:`PAIR_LEVEL` per :data:`PAIR_KEYS`.

    Each run's tail is the mean of its last :data:`PAIR_WINDOW` finite values. Over the N eager runs' tails,
    their mean and sample standard deviation s give the two-sided prediction interval for one more run from
    the same (normal) distribution, mean +- t * s * sqrt(1 + 1/N), t Student's quantile at
    (1 + PAIR_LEVEL) / 2 with N - 1 degrees of freedom; the graph run's tail is within or not.

    Args:
        runs: Each run's logged values per key, by name: ``"graphs"`` the graph run, every other an eager run.

    Returns:
        ``level``, ``window``, ``eager_runs`` (N) and per key (``metrics``) the ``tails`` by run, ``mean``,
        ``sd``, ``half_width``, ``low``, ``high`` and ``within``; ``passed``, whether every key is within.
        Fewer than 2 eager tails give no interval (nulls); that or no graph tail gives ``within`` null, and
        so ``passed``.
    """
    import numpy as np
    from scipy.stats import t

    eager = [name for name in runs if name != "graphs"]
    metrics: dict[str, dict[str, Any]] = {}
    for key in PAIR_KEYS:
        tails = {name: _tail_mean(run.get(key, [])) for name, run in runs.items()}
        row: dict[str, Any] = {"tails": tails}
        row |= dict.fromkeys(("mean", "sd", "half_width", "low", "high", "within"))
        eager_tails = [tails[name] for name in eager]
        if len(eager) >= 2 and None not in eager_tails:
            mean, sd = float(np.mean(eager_tails)), float(np.std(eager_tails, ddof=1))
            quantile = float(t.ppf((1.0 + PAIR_LEVEL) / 2.0, len(eager) - 1))
            half_width = quantile * sd * math.sqrt(1.0 + 1.0 / len(eager))
            row |= {"mean": mean, "sd": sd, "half_width": half_width}
            row |= {"low": mean - half_width, "high": mean + half_width}
            if tails.get("graphs") is not None:
                row["within"] = abs(tails["graphs"] - mean) <= half_width
        metrics[key] = row
    verdicts = [row["within"] for row in metrics.values()]
    passed = None if None in verdicts else all(verdicts)
    return {
        "level": PAIR_LEVEL,
        "window": PAIR_WINDOW,
        "eager_runs": len(eager),
        "metrics": metrics,
        "passed": passed,
    }


def guarded(measure: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """``measure()``, or ``{"graphs_error": ...}`` when it raises: a failed capture costs the run its graph
    figures, never the eager figures measured before it (the traceback goes to stderr)."""
    import sys
    import traceback

    try:
        return measure()
    except Exception as error:  # any failure of the graph path is a result to record
        traceback.print_exc(file=sys.stderr)
        return {"graphs_error": f"{type(error).__name__}: {error}"[:1000]}


def graphs_wanted(args: argparse.Namespace) -> bool:
    """Whether the bench also measures the graph settings: on CUDA unless ``--eager-only``."""
    return args.device.startswith("cuda") and not args.eager_only


def env_steps(args: argparse.Namespace, env: Any, synchronize: Callable[[str], None]) -> dict[str, Any]:
    """The env step as graphs (:class:`~legged_thermal.learning.graph_rollout.GraphStepEnv`), with random
    actions drawn on the device before each step as ``bench_env`` draws them; timed as ``bench_env`` times
    ``env.step``."""
    import torch

    from legged_thermal.learning.graph_capture import WARMUP_STEPS
    from legged_thermal.learning.graph_rollout import GraphStepEnv

    generator = torch.Generator(device=env.device).manual_seed(args.seed)
    actions = torch.empty(env.num_envs, env.num_actions, device=env.device)
    graph_env = GraphStepEnv(env)
    with torch.inference_mode():
        for _ in range(max(args.warmup, WARMUP_STEPS + 1)):  # the warm-up steps and the capture
            graph_env.step(actions.normal_(generator=generator))
        synchronize(args.device)
        t0 = time.perf_counter()
        for _ in range(args.steps):
            graph_env.step(actions.normal_(generator=generator))
        synchronize(args.device)
        elapsed = time.perf_counter() - t0
    return {"env_steps_per_s": args.steps * env.num_envs / elapsed, "elapsed_s": elapsed}


def _rollout(runner: Any) -> Any:
    """rsl-rl's rollout loop (act, env.step, process_env_step) on the runner's env (a
    :class:`~legged_thermal.learning.graph_rollout.GraphStepEnv` with ``env.graph_step``), without the
    logger; the last observations."""
    env, alg = runner.env, runner.alg
    obs = env.get_observations()
    for _ in range(runner.cfg["num_steps_per_env"]):
        actions = alg.act(obs)
        obs, rewards, dones, extras = env.step(actions)
        alg.process_env_step(obs, rewards, dones, extras)
    return obs


def _storage_tensors(storage: Any) -> dict[str, Any]:
    tensors = {f"obs/{key}": value for key, value in storage.observations.items()}
    tensors |= {name: getattr(storage, name) for name in ("actions", "rewards", "dones", "values")}
    tensors |= {"actions_log_prob": storage.actions_log_prob, "returns": storage.returns}
    tensors |= {"advantages": storage.advantages}
    return tensors | {f"param/{i}": p for i, p in enumerate(storage.distribution_params)}


def _time_local_differences(reference: dict[str, Any], other: dict[str, Any]) -> dict[str, Any]:
    """Each time-local storage field's absolute difference, (T, N, columns)."""
    steps, envs = reference["actions"].shape[:2]
    return {
        key: (reference[key].float() - other[key].float()).abs().reshape(steps, envs, -1)
        for key in reference
        if key not in TIME_GLOBAL
    }


def per_env_differences(reference: dict[str, Any], other: dict[str, Any]) -> Any:
    """(T, N): each step's and env's largest absolute difference over the time-local storage fields."""
    import torch

    differences = _time_local_differences(reference, other).values()
    return torch.stack([difference.amax(-1) for difference in differences]).amax(0)


def fields_apart(reference: dict[str, Any], other: dict[str, Any], step: int, top: int = 5) -> dict[str, Any]:
    """At ``step``, the :data:`SPREAD_QUANTILE` over envs of each time-local field's largest difference, the
    ``top`` largest, and the columns of each where it is largest (``obs/critic[41]``): which tensor a capture
    got wrong."""
    import torch

    found = {}
    for key, difference in _time_local_differences(reference, other).items():
        per_column = torch.quantile(difference[step], SPREAD_QUANTILE, dim=0)
        for column in per_column.argsort(descending=True)[:top].tolist():
            found[f"{key}[{column}]"] = float(f"{per_column[column]:.3g}")
    return dict(sorted(found.items(), key=lambda item: -item[1])[:top])


def relative_departure(before: list[Any], reference: list[Any], other: list[Any]) -> float:
    """How far ``other``'s weights land from ``reference``'s after the same update from ``before``, relative
    to how far ``reference`` moved: ||other - reference|| / ||reference - before|| over every tensor (0 when
    they agree; infinite when they differ after a reference that did not move). A skipped or repeated
    mini-batch, a stale gradient or a wrong learning rate is of the order 0.1-1; rounding is far under."""
    import torch

    def norm(a: list[Any], b: list[Any]) -> float:
        return math.sqrt(sum(float(torch.sum((x - y).double() ** 2)) for x, y in zip(a, b, strict=True)))

    apart, moved = norm(other, reference), norm(reference, before)
    if moved > 0.0:
        return apart / moved
    return 0.0 if apart == 0.0 else math.inf


def check(args: argparse.Namespace, task_config: Callable[[list[str]], Any]) -> dict[str, Any]:
    """One rollout and one update, eagerly twice and with graphs, from the same state: three envs of
    ``--check-envs`` built alike, runners seeded alike, the same random draws.

    The rollout's first :data:`~legged_thermal.learning.graph_capture.WARMUP_STEPS` steps run eagerly in
    all three, the next is the graph runner's captured step, the rest are replays; the two eager rollouts'
    difference is the spread that the graph rollout's is judged by (:data:`CHECK_TOLERANCES`). The update
    runs on the eager rollout copied into the graph runner's storage.

    Args:
        args: The bench's arguments (``check_envs``, ``device``, ``seed``).
        task_config: The bench's config builder (overrides -> TaskConfig).

    Returns:
        Per step of the rollout, the :data:`SPREAD_QUANTILE` over envs of the eager-vs-eager
        (``spread_per_step``) and eager-vs-graph (``graph_per_step``) differences and the graph's largest
        (``graph_max_per_step``); ``rollout_over_spread``, the largest ratio of the graph's to the spread
        plus :data:`SPREAD_FLOOR`, at ``worst_step``, and there the fields furthest apart
        (:func:`fields_apart`); the largest differences of the weights and losses after the update; with
        :data:`CHECK_TOLERANCES`, the keys that exceed them (``failed``) and ``passed``.
    """
    import torch

    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.learning.runner import make_runner

    quiet = [f"env.num_envs={args.check_envs}", 'train.runner.console="quiet"']
    runners = []
    for overrides in ([], [], list(GRAPH_SETTINGS)):
        cfg = task_config([*quiet, *overrides])
        env = A1ThermalEnv(cfg, device=args.device)
        with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the models
            runners.append(make_runner(env, cfg.train, None))  # seeds torch with the task's seed
    eager, again, graph = runners
    for runner in runners:
        torch.manual_seed(args.seed)
        runner.alg.train_mode()
        with torch.inference_mode():
            runner.alg.compute_returns(_rollout(runner))
    reference, captured = _storage_tensors(eager.alg.storage), _storage_tensors(graph.alg.storage)
    spread = per_env_differences(reference, _storage_tensors(again.alg.storage))
    apart = per_env_differences(reference, captured)
    spread_q, apart_q = (torch.quantile(d, SPREAD_QUANTILE, dim=1) for d in (spread, apart))
    ratio = apart_q / (spread_q + SPREAD_FLOOR)
    worst = int(ratio.argmax())
    worst_fields = fields_apart(reference, captured, worst)
    with torch.inference_mode():  # the rollout's tensors are inference tensors
        for name, tensor in captured.items():
            tensor.copy_(reference[name])

    def weights(runner: Any) -> list[Any]:
        models = (runner.alg.actor, runner.alg.critic)
        return [p.detach().clone() for model in models for p in model.parameters()]

    before = weights(eager)
    losses = []
    for runner in (eager, graph):
        torch.manual_seed(args.seed + 1)  # the same mini-batch order
        losses.append(runner.alg.update())
    after_eager, after_graph = weights(eager), weights(graph)
    result = {
        "envs": args.check_envs,
        "spread_per_step": [float(f"{d:.3g}") for d in spread_q.tolist()],
        "graph_per_step": [float(f"{d:.3g}") for d in apart_q.tolist()],
        "graph_max_per_step": [float(f"{d:.3g}") for d in apart.amax(1).tolist()],
        "rollout_over_spread": float(ratio[worst]),
        "worst_step": worst,
        "fields_apart_at_worst_step": worst_fields,
        "update_weights_rel_diff": relative_departure(before, after_eager, after_graph),
        "update_weights_max_abs_diff": max(
            float((p - q).abs().max()) for p, q in zip(after_eager, after_graph, strict=True)
        ),
        "update_losses_max_abs_diff": max(abs(losses[0][k] - losses[1][k]) for k in losses[0]),
    }
    failed = sorted(k for k, bound in CHECK_TOLERANCES.items() if not result[k] <= bound)
    return {**result, "tolerances": CHECK_TOLERANCES, "failed": failed, "passed": not failed}
