"""The graph-ready PPO + HIO update (legged_thermal.learning.graph_update's GraphUpdateHIOPPO, chosen by
train.ppo.graph_update as rsl-rl's algorithm class) on the CPU, where it runs eagerly:
the same result as rsl-rl's eager update, no host read in a mini-batch step and one per update, rsl-rl's
adaptive learning-rate rule on the device, checkpoints that move between the two, and the errors."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
from collections.abc import Iterator

import pytest
import torch
from learning_fakes import collect_rollout, small_cfg
from test_graph_capture import StandIns
from test_symmetry import FakeA1Env

from legged_thermal.config import ConfigError, build
from legged_thermal.learning.config import HIOConfig, PolicyConfig, PPOConfig, SymmetryConfig, TrainConfig
from legged_thermal.learning.graph_capture import WARMUP_STEPS
from legged_thermal.learning.graph_update import GraphUpdateHIOPPO
from legged_thermal.learning.ppo import HIOPPO
from legged_thermal.learning.rsl_cfg import make_train_cfg, observation_layout
from legged_thermal.learning.rsl_mirror import adaptive_learning_rate
from legged_thermal.learning.runner import make_runner

MIRROR = SymmetryConfig(use_mirror_loss=True, mirror_loss_coeff=0.2)
TASK = PPOConfig(learning_rate=1e-4, entropy_coef=0.005, symmetry=MIRROR)
"""The task's PPO settings (a1_thermal.toml: mirror loss, entropy 0.005); from 1e-4 the adaptive rate
rises, holds inside the band, falls to its floor and rises again over two updates of the fake env."""
CASES = {
    "task": (TASK, HIOConfig(), PolicyConfig()),
    "augmented": (
        PPOConfig(
            desired_kl=1.0,  # the rate grows to its cap, until the KL leaves the band above
            normalize_advantage_per_mini_batch=True,
            use_clipped_value_loss=False,
            symmetry=SymmetryConfig(use_data_augmentation=True, use_mirror_loss=True, mirror_loss_coeff=1.0),
        ),
        HIOConfig(),
        PolicyConfig(),
    ),
    "fixed": (
        PPOConfig(schedule="fixed", optimizer="adamw", learning_rate=3e-4),
        HIOConfig(learning_rate=1e-3),
        PolicyConfig(actor_obs_normalization=True, critic_obs_normalization=True),
    ),
}
HOST_READS = (
    "nonzero", "item", "tolist", "__bool__", "__int__", "__float__", "__index__", "masked_select", "cpu",
    "numpy",
)  # fmt: skip
"""Tensor methods that copy to the host (a wait for the GPU), as in test_env's no-sync check."""


class SpecReadingEnv(FakeA1Env):
    """The fake A1 env whose ``policy_spec()`` reads a tensor to the host, as the real env's does."""

    def policy_spec(self) -> dict:
        return super().policy_spec() | {"default_joint_pos": torch.zeros(12).tolist()}


def make_alg(
    ppo: PPOConfig = TASK,
    hio: HIOConfig | None = None,
    policy: PolicyConfig | None = None,
    *,
    graph: bool,
    env: FakeA1Env | None = None,
) -> tuple[HIOPPO, FakeA1Env]:
    """HIOPPO (seeded by the runner) for the fake A1 env, with or without the graph update."""
    env = env or FakeA1Env()
    ppo = dataclasses.replace(ppo, graph_update=graph)
    cfg = TrainConfig(ppo, hio or HIOConfig(), policy or PolicyConfig(), small_cfg().runner)
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the models
        alg = make_runner(env, cfg, None).alg
    assert isinstance(alg, HIOPPO) and isinstance(alg, GraphUpdateHIOPPO) == graph
    return alg, env


def train_twice(alg: HIOPPO, env: FakeA1Env) -> list[dict[str, float]]:
    """Two rollouts and updates, the random draws seeded alike for every algorithm."""
    losses = []
    for iteration in range(2):
        torch.manual_seed(10 + iteration)
        collect_rollout(alg, env, steps=8)
        torch.manual_seed(20 + iteration)  # the same permutation for the eager and the graph update
        losses.append(alg.update())
    return losses


TOLERANCES = {torch.float64: {"atol": 1e-12, "rtol": 1e-9}, torch.float32: {"atol": 1e-5, "rtol": 1e-4}}
"""Float64 shows the same math (differences of rounding only); float32 is what trains, where Adam turns
the rounding of near-zero gradients into weight differences of up to ~1e-6 at a learning rate of 1e-2."""


@pytest.fixture(params=[torch.float64, torch.float32], ids=["float64", "float32"])
def dtype(request: pytest.FixtureRequest) -> Iterator[torch.dtype]:
    """Build and train in this default dtype."""
    previous = torch.get_default_dtype()
    torch.set_default_dtype(request.param)
    yield request.param
    torch.set_default_dtype(previous)


def assert_same_training_state(eager: HIOPPO, graph: HIOPPO, atol: float, rtol: float) -> None:
    """Same weights, learning rates and optimiser states (the graph's saved as the eager's are)."""
    for model in ("actor", "critic"):
        for key, value in getattr(eager, model).state_dict().items():
            torch.testing.assert_close(getattr(graph, model).state_dict()[key], value, atol=atol, rtol=rtol)
    assert graph.learning_rate == pytest.approx(eager.learning_rate, rel=max(rtol, 1e-7))
    for optimizers in (
        (eager.optimizer, graph.optimizer),
        (eager.encoder.optimizer, graph.encoder.optimizer),
    ):
        expected, saved = (optimizer.state_dict() for optimizer in optimizers)
        rate = expected["param_groups"][0]["lr"]
        assert saved["param_groups"][0]["lr"] == pytest.approx(rate, rel=max(rtol, 1e-7))
        assert [group | {"lr": 0} for group in saved["param_groups"]] == [
            group | {"lr": 0} for group in expected["param_groups"]
        ]
        for index, state in expected["state"].items():
            assert saved["state"][index]["step"].device.type == "cpu"
            for key, value in state.items():  # exp_avg_sq is ~grad^2: absolute tolerance squared
                tolerance = (
                    {"atol": atol**2, "rtol": rtol} if key == "exp_avg_sq" else {"atol": atol, "rtol": rtol}
                )
                torch.testing.assert_close(saved["state"][index][key], value, **tolerance)


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_graph_update_matches_the_eager_update(case: str, dtype: torch.dtype) -> None:
    """Same state, same mini-batches: the same weights, learning rates, optimiser states and losses."""
    ppo, hio, policy = CASES[case]
    (eager, eager_env), (graph, graph_env) = (make_alg(ppo, hio, policy, graph=g) for g in (False, True))
    eager_losses, graph_losses = train_twice(eager, eager_env), train_twice(graph, graph_env)
    tolerance = TOLERANCES[dtype]
    assert_same_training_state(eager, graph, **tolerance)
    for expected, losses in zip(eager_losses, graph_losses, strict=True):
        assert list(losses) == list(expected)
        for key, value in expected.items():
            assert losses[key] == pytest.approx(value, rel=tolerance["rtol"], abs=tolerance["atol"]), key
    adaptive = ppo.schedule == "adaptive"
    assert (eager.learning_rate != ppo.learning_rate) == adaptive  # the case exercises its schedule


def forbid_host_reads(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make every tensor-to-host read raise, boolean-mask indexing included (test_env's technique)."""

    def host_read(*args, **kwargs):
        raise AssertionError("host read in the graph update")

    def without_mask_indexing(index_op):
        def checked(tensor, index, *value):
            items = index if isinstance(index, tuple) else (index,)
            if any(isinstance(i, torch.Tensor) and i.dtype == torch.bool for i in items):
                raise AssertionError("boolean-mask indexing (a host sync) in the graph update")
            return index_op(tensor, index, *value)

        return checked

    for name in HOST_READS:
        monkeypatch.setattr(torch.Tensor, name, host_read)
    for name in ("__getitem__", "__setitem__"):
        monkeypatch.setattr(torch.Tensor, name, without_mask_indexing(getattr(torch.Tensor, name)))
    monkeypatch.setattr(torch, "nonzero", host_read)


def test_a_mini_batch_step_makes_no_host_read(monkeypatch: pytest.MonkeyPatch) -> None:
    """The captured work (encoder step, PPO step with the mirror loss and the KL rule, both optimisers),
    on its first call (fresh optimiser state, the mirror's first use) and on a later one."""
    alg, env = make_alg(graph=True, env=SpecReadingEnv())
    collect_rollout(alg, env, steps=8)
    alg._bind_sources()
    index = torch.randperm(128)[:32]
    before = [p.detach().clone() for p in alg.actor.parameters()]
    forbid_host_reads(monkeypatch)
    alg.mini_batch_step(index)
    alg.mini_batch_step(index.flip(0))
    monkeypatch.undo()
    assert all(not torch.equal(a, p) for a, p in zip(before, alg.actor.parameters(), strict=True))
    assert alg.sums.isfinite().all() and alg.sums[0] > 0  # the value loss was added


def test_an_update_reads_the_host_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """All of ``update()`` (20 mini-batches, the drift KL, the loss means) makes one host copy."""
    alg, env = make_alg(graph=True, env=SpecReadingEnv())
    reads = []
    tolist = torch.Tensor.tolist
    for _ in range(2):  # the second update copies the new advantages into the first one's sources
        collect_rollout(alg, env, steps=8)
        forbid_host_reads(monkeypatch)
        monkeypatch.setattr(torch.Tensor, "tolist", lambda t: reads.append(t.shape) or tolist(t))
        losses = alg.update()
        monkeypatch.undo()
        assert all(math.isfinite(value) for value in losses.values())
    assert reads == [torch.Size([len(losses) + 1])] * 2  # every loss, the learning rate and the drift KL


@pytest.mark.parametrize(
    ("lr", "kl", "expected"),
    [
        (1e-3, 0.05, 1e-3 / 1.5),  # above the band (KL > 2 * 0.01): divided by 1.5
        (1e-3, 0.021, 1e-3 / 1.5),
        (1e-3, 0.019, 1e-3),  # inside the band: kept
        (1e-3, 0.0051, 1e-3),
        (1e-3, 0.0049, 1.5e-3),  # below the band (0 < KL < 0.01 / 2): times 1.5
        (1e-3, 0.0, 1e-3),  # rsl-rl grows the rate only for a positive KL
        (1.2e-5, 0.05, 1e-5),  # 8e-6 floored at 1e-5
        (8e-3, 0.001, 1e-2),  # 1.2e-2 capped at 1e-2
        (1e-3, float("nan"), 1e-3),  # no comparison holds: kept
    ],
)
def test_the_adaptive_rate_follows_rsl_rl_rule(lr: float, kl: float, expected: float) -> None:
    """rsl-rl 5.5.1: max(1e-5, lr / 1.5) if KL > 2 * desired, min(1e-2, lr * 1.5) if 0 < KL < desired / 2."""
    new = adaptive_learning_rate(torch.tensor(lr), torch.tensor(kl), desired_kl=0.01)
    assert new.shape == () and float(new) == pytest.approx(expected, rel=1e-6)


def test_checkpoints_move_between_the_eager_and_the_graph_update() -> None:
    """A graph-update checkpoint is an eager one (float rate, steps on the CPU); either loads into
    either, and from the loaded state both updates step alike."""
    source, env = make_alg(graph=True)
    train_twice(source, env)
    buffer = io.BytesIO()
    torch.save(source.save(), buffer)
    loaded = []
    for graph in (False, True):
        buffer.seek(0)
        saved = torch.load(buffer, weights_only=False)
        for key in ("optimizer_state_dict", "hio_optimizer_state_dict"):
            group = saved[key]["param_groups"][0]
            assert type(group["lr"]) is float and not group["fused"] and not group["capturable"]
        alg, alg_env = make_alg(graph=graph)
        alg.load(saved, None, strict=True)
        assert type(alg.learning_rate) is float and alg.learning_rate == pytest.approx(source.learning_rate)
        loaded.append((alg, alg_env))
    graph_alg = loaded[1][0]
    assert graph_alg.optimizer.param_groups[0]["lr"] is graph_alg.lr_on_device
    assert float(graph_alg.lr_on_device) == pytest.approx(source.learning_rate)
    for alg, alg_env in loaded:
        train_twice(alg, alg_env)
    assert_same_training_state(loaded[0][0], graph_alg, **TOLERANCES[torch.float32])


def test_the_graphs_are_captured_once_and_again_after_a_load(monkeypatch: pytest.MonkeyPatch) -> None:
    """The CUDA control flow with stand-ins for the stream and the graph (whose replay runs the step): three
    warm-up steps, one capture, replays for the rest of the run, the same state as the eager update; the
    normaliser's replaced buffers put back; a checkpoint loaded into the optimisers captures again."""
    policy = PolicyConfig(actor_obs_normalization=True, critic_obs_normalization=True)
    (eager, eager_env), (alg, env) = (make_alg(policy=policy, graph=graph) for graph in (False, True))
    stand_ins = StandIns(alg.graphs, monkeypatch)
    train_twice(eager, eager_env)
    train_twice(alg, env)
    assert stand_ins.take() == ["warm-up"] * WARMUP_STEPS + ["capture"] + ["replay"] * (17 + 20)
    assert_same_training_state(eager, alg, **TOLERANCES[torch.float32])
    modules = {id(alg.actor): alg.actor, id(alg.critic): alg.critic}
    assert len(alg.buffers.pinned) == 8  # the normalisers' mean, var, std and count
    assert all(modules[m].get_buffer(name) is buffer for (m, name), buffer in alg.buffers.pinned.items())
    assert alg.actor.obs_normalizer.count > 0  # the pinned buffers hold the updated statistics
    buffer = io.BytesIO()
    torch.save(alg.save(), buffer)
    buffer.seek(0)
    alg.load(torch.load(buffer, weights_only=False), None, strict=True)
    stand_ins.take()
    train_twice(alg, env)
    assert stand_ins.take() == ["warm-up"] * WARMUP_STEPS + ["capture"] + ["replay"] * (17 + 20)


def test_bad_combinations_are_clear_errors() -> None:
    with pytest.raises(ConfigError, match=r"ppo.graph_update: expected false with optimizer 'sgd'"):
        build(TrainConfig, overrides=["ppo.graph_update=true", 'ppo.optimizer="sgd"'])
    with pytest.raises(ConfigError, match=r"graph_update = true needs train.hio.enabled = true"):
        build(TrainConfig, overrides=["ppo.graph_update=true", "hio.enabled=false"])
    env = FakeA1Env()
    cfg = make_train_cfg(TrainConfig(ppo=PPOConfig(graph_update=True)), observation_layout(env))
    for setting, message in (
        ({"multi_gpu": {"global_rank": 0, "local_rank": 0, "world_size": 2}}, "one GPU, got world size 2"),
        ({"multi_gpu": None, "algorithm": cfg["algorithm"] | {"optimizer": "rmsprop"}}, "got RMSprop"),
    ):
        with pytest.raises(ValueError, match=message), contextlib.redirect_stdout(io.StringIO()):
            HIOPPO.construct_algorithm(env.get_observations(), env, cfg | setting, "cpu")
