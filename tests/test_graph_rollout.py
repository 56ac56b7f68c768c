"""The graph rollout (legged_thermal.learning.graph_rollout's GraphStepEnv, which rsl-rl's own loop steps)
on the CPU, where its steps run eagerly: the eager rollout's storage, weights and logs from the same seed,
with the CUDA control flow run through stand-ins for the graphs (warm-up, one capture, replays across
iterations and a checkpoint load, a capture again when an env tensor changes shape); no host read in a
rollout (policy and encoder inference, the env, the storage and logger writes) but the NaN flag at its end;
host state that a replay would not change is an error; the state carry."""

from __future__ import annotations

import contextlib
import io
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import torch
from learning_fakes import collect_rollout
from test_graph_capture import CAPTURE, REPLAY, StandIns
from test_graph_update import forbid_host_reads

from legged_thermal.config import ConfigError, build
from legged_thermal.envs.config import TaskConfig
from legged_thermal.envs.tasks import TASKS
from legged_thermal.learning.graph_capture import WARMUP_STEPS
from legged_thermal.learning.graph_rollout import GraphStepEnv
from legged_thermal.learning.graph_state import StateCarry, host_changes
from legged_thermal.learning.runner import ResumableRunner, make_runner

NUM_ENVS, STEPS = 4, 6
OVERRIDES = (
    f"env.num_envs={NUM_ENVS}",
    f"train.runner.num_steps_per_env={STEPS}",
    'train.runner.console="quiet"',
    'sim.terrain="plane"',  # builds in a second; the heightfield takes five
    "randomisation.payload_mass.interval_s=0.1",  # due every 5 steps: eager steps amid the replays
    "randomisation.joint_friction.interval_s=0.1",  # refreshes the solver's model at the next step
    "rewards.motor_temperature_cbf.weight_ramp_steps=[0, 50]",  # the reward ramp runs in every step
)
"""Small, quick, and every host-side part of a step at work; the task's randomisation curriculum (4800
steps) changes the reset terms' ranges in every step anyway."""


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    """One torch thread: on the shared two-core machine the update's matmuls otherwise take 100x longer."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def task_config(*overrides: str) -> TaskConfig:
    return build(TaskConfig, TASKS.get("a1_thermal").files(), [*OVERRIDES, *overrides])


def make(tmp_path: Path | None, *, graph: bool, overrides: tuple[str, ...] = ()) -> ResumableRunner:
    """A runner on a fresh CPU env (Newton backend), seeded by the task's seed."""
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    cfg = task_config(*overrides)
    env = A1ThermalEnv(cfg, device="cpu")
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the models
        runner = make_runner(env, cfg.train, tmp_path, graph_step=graph)
    assert isinstance(runner.env, GraphStepEnv) == graph
    return runner


def rollout_stand_ins(step: GraphStepEnv, monkeypatch: pytest.MonkeyPatch) -> StandIns:
    """The CUDA control flow of a :class:`GraphStepEnv` on the CPU, through the stand-ins for its graphs'
    side stream and captures (a replay runs the captured Python again into the capture's tensors); every
    warm-up, capture, replay and eager step is listed.

    A real replay reads the tensors the capture saw: before each replay, every tensor of the env's objects
    must be the one it was when the graph was captured (but the outputs in ``env.extras``)."""

    def identities() -> dict[str, int]:
        return {k: v for k, v in step.carry.identities().items() if not k.startswith("A1ThermalEnv.extras")}

    return StandIns(step.graphs, monkeypatch, seen=identities)


def learn(runner: ResumableRunner, iterations: int, seed: int = 5) -> list[dict[str, float]]:
    """``iterations`` iterations with the policy's random draws seeded; returns the logged scalars."""
    torch.manual_seed(seed)
    scalars: list[dict[str, float]] = []
    runner.logger.on_iteration = lambda it, s: scalars.append(s)
    runner.learn(iterations, init_at_random_ep_len=True)
    return scalars


def assert_same_training(eager: ResumableRunner, graph: ResumableRunner) -> None:
    """Bitwise the same rollout storage, weights, optimiser states and episode statistics."""
    for a, b in ((eager.alg.storage, graph.alg.storage),):
        for key in a.observations.keys():  # noqa: SIM118 (TensorDict)
            assert torch.equal(a.observations[key], b.observations[key]), key
        for name in ("actions", "rewards", "dones", "values", "actions_log_prob", "returns"):
            assert torch.equal(getattr(a, name), getattr(b, name)), name
        for p, q in zip(a.distribution_params, b.distribution_params, strict=True):
            assert torch.equal(p, q)
    for model in ("actor", "critic"):
        for key, value in getattr(eager.alg, model).state_dict().items():
            assert torch.equal(getattr(graph.alg, model).state_dict()[key], value), key
    assert eager.alg.learning_rate == graph.alg.learning_rate
    assert list(eager.logger.rewbuffer) == list(graph.logger.rewbuffer)
    assert list(eager.logger.lenbuffer) == list(graph.logger.lenbuffer)
    assert eager.env.common_step_counter == graph.env.common_step_counter


@pytest.mark.parametrize("flow", ["cpu", "cuda-stand-ins"])
def test_the_graph_rollout_matches_the_eager_rollout(
    flow: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two iterations from the same seed (random episode lengths, resets, interval randomisation, the
    curricula): the same storage, weights and logged scalars as rsl-rl's eager loop. Through the stand-ins:
    three warm-up steps, one captured step, replays but for the steps with an interval term due."""
    eager, graph = make(tmp_path / "eager", graph=False), make(tmp_path / "graph", graph=True)
    stand_ins = rollout_stand_ins(graph.env, monkeypatch) if flow != "cpu" else None
    expected, logged = learn(eager, 2), learn(graph, 2)
    assert_same_training(eager, graph)
    assert [list(s) for s in logged] == [list(s) for s in expected]
    for scalars, reference in zip(logged, expected, strict=True):
        for tag, value in reference.items():
            if not tag.startswith("Perf/"):
                assert scalars[tag] == value or (math.isnan(value) and math.isnan(scalars[tag])), tag
    assert "randomisation/curriculum" in logged[0] and logged[0]["randomisation/curriculum"] > 0.0
    if stand_ins is not None:
        flow_calls = ["warm-up"] * WARMUP_STEPS + CAPTURE
        for is_due in interval_due(eager.env.dt, 0.1, 2 * STEPS)[WARMUP_STEPS + 1 :]:
            flow_calls += ["eager"] if is_due else REPLAY
        assert stand_ins.take() == flow_calls
        assert "eager" in flow_calls


def interval_due(dt: float, interval_s: float, steps: int) -> list[bool]:
    """Whether an interval term is due in each step, by the randomisation manager's sums."""
    due, clock = [], 0.0
    for _ in range(steps):
        clock += dt
        due.append(clock >= interval_s)
        clock = 0.0 if due[-1] else clock
    return due


def test_the_graphs_replay_across_a_load_and_capture_again_when_a_tensor_changes_shape(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The env's graphs read no module: iterations (the normaliser's buffers replaced by each update) and a
    checkpoint loaded into the runner replay them; an env tensor that outside code replaced with another
    shape captures again."""
    runner = make(tmp_path, graph=True, overrides=("train.policy.actor_obs_normalization=true",))
    env = runner.env
    stand_ins = rollout_stand_ins(env, monkeypatch)
    captured = ["warm-up"] * WARMUP_STEPS + CAPTURE
    learn(runner, 1)
    assert [c for c in stand_ins.take() if c != "eager"][: len(captured)] == captured
    learn(runner, 1)
    runner.load(tmp_path / "model_1.pt")
    learn(runner, 1)
    assert "capture" not in stand_ins.take()
    env.env.foot_air_time = torch.zeros(env.num_envs, 5)  # another shape: the graphs cannot read it in place
    env.put_back_replaced_tensors()
    assert not env.graphs.captured() and env.graphs.warmup_left() == WARMUP_STEPS


def test_a_rollout_reads_nothing_to_the_host_but_its_nan_flag(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A whole rollout as rsl-rl's loop runs it: the policy's inference (HIO encoder, sampling, value), the
    env's graph steps (host part, both graphs' work, the simulator, resets), ``process_env_step`` and the
    logger's bookkeeping read no tensor or Warp array to the host; the env reads its NaN flag once at the
    end. (A step with an interval term due is the host's: the joint terms' model refresh reads the host.)"""
    import warp as wp

    intervals = ("randomisation.payload_mass.interval_s=20.0", "randomisation.joint_friction.interval_s=20.0")
    runner = make(tmp_path, graph=True, overrides=intervals)
    alg, env, logger = runner.alg, runner.env, runner.logger
    logger.init_logging_writer()
    collect_rollout(alg, env, STEPS, logger=logger)  # first-call work (lazy buffers, warm-up) unchecked
    alg.storage.clear()
    env.episode_length_buf[:2] = env.max_episode_length - 3  # envs 0 and 1 time out in the third step
    forbid_host_reads(monkeypatch)
    monkeypatch.setattr(wp.array, "numpy", lambda *a, **k: pytest.fail("Warp array read to the host"))
    reads: list[tuple[int, ...]] = []
    monkeypatch.setattr(torch.Tensor, "__bool__", lambda t: reads.append(tuple(t.shape)) or False)
    collect_rollout(alg, env, STEPS, logger=logger)
    monkeypatch.undo()
    assert reads == [()]  # the NaN flag
    assert alg.storage.step == STEPS and alg.storage.dones[2, :2].all()
    assert len(logger.ep_extras) == 2 * STEPS and len(logger.episodes.pending) == 2 * STEPS


def test_a_captured_step_that_changes_host_state_fails_naming_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """A reset-mode payload edits the solver's model, which the host hands over at the next step: its flag
    would be set by the capture only, never by a replay."""
    runner = make(None, graph=True, overrides=('randomisation.payload_mass.mode="reset"',))
    rollout_stand_ins(runner.env, monkeypatch)
    message = r"A1Sim._model_changes: 0 -> \d+.*env.graph_step=false"
    with pytest.raises(RuntimeError, match=message):
        collect_rollout(runner.alg, runner.env, STEPS)
    assert not runner.env.graphs.captured()  # the failed capture left no graphs


def test_the_state_carry_keeps_each_tensor_in_place() -> None:
    class Thing:
        def __init__(self) -> None:
            self.x = torch.zeros(3)
            self.means = {"a": torch.zeros(())}
            self.count = 0

    thing = Thing()
    carry = StateCarry([thing])
    x, a = thing.x, thing.means["a"]
    thing.x, thing.means["a"], thing.count = torch.ones(3), torch.tensor(2.0), 1
    assert not carry.carry()
    assert thing.x is x and torch.equal(x, torch.ones(3)) and thing.means["a"] is a and float(a) == 2.0
    before = carry.host_state()
    thing.count, thing.means["b"] = 2, None
    assert host_changes(before, carry.host_state()) == [
        "Thing.count: 1 -> 2",
        "Thing.means['b']: '(none)' -> None",
    ]
    thing.x = torch.ones(4)
    with pytest.raises(RuntimeError, match=r"Thing.x became torch.float32 \(4,\)"):
        carry.carry()
    assert carry.carry(strict=False) and carry.static[(id(thing), "x")][2] is thing.x


def test_staged_draws_are_the_calls_own(monkeypatch: pytest.MonkeyPatch) -> None:
    """A staged term's call returns the samples it would have drawn, and draws nothing itself."""
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    envs = [A1ThermalEnv(task_config(), device="cpu") for _ in range(2)]
    mask = envs[0].all_envs
    envs[1].randomisation.stage("reset", NUM_ENVS, torch.device("cpu"))
    for env in envs:
        env.randomisation.apply("reset", env, mask)
    for name, samples in envs[0].randomisation.last_samples.items():
        assert torch.equal(envs[1].randomisation.last_samples[name], samples), name
    envs[1].randomisation.unstage()
    assert all(term.staged is None for term in envs[1].randomisation.terms)


def test_graph_step_needs_the_hio_encoder_and_a_split_env() -> None:
    with pytest.raises(ConfigError, match=r"env.graph_step = true needs train.hio.enabled = true"):
        task_config("env.graph_step=true", "train.hio.enabled=false")
    with pytest.raises(ValueError, match="lacks apply_actions"):
        GraphStepEnv(object_with_device())


def object_with_device() -> Any:
    class Env:
        device = "cpu"

    return Env()
