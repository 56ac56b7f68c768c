"""Tests of the HIO encoder and the PPO + HIO algorithm (legged_thermal.learning.hio, .ppo) on CPU, with the
tiny fake environment of learning_fakes."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from learning_fakes import FRAME, HISTORY, FakeEnv, collect_rollout, small_cfg
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from legged_thermal.learning.config import HIOConfig, PPOConfig, RunnerConfig, TrainConfig
from legged_thermal.learning.export import load_exported_policy
from legged_thermal.learning.hio import HIOEncoder, sinkhorn_knopp
from legged_thermal.learning.models import HIO_CODE_KEY, HIO_TARGET_KEY
from legged_thermal.learning.ppo import HIOPPO, tf32_matmul
from legged_thermal.learning.runner import make_runner, train


def test_hio_losses_decrease_on_fixed_batch() -> None:
    torch.manual_seed(0)
    encoder = HIOEncoder(FRAME, HISTORY)
    history = torch.randn(256, HISTORY * FRAME)
    next_frame = torch.tanh(history[:, :FRAME] + 0.1 * torch.randn(256, FRAME))
    next_velocity = history[:, :3] * 0.5
    losses = [encoder.update(history, next_frame, next_velocity) for _ in range(50)]
    assert losses[-1]["vel_mse"] < 0.5 * losses[0]["vel_mse"]
    assert losses[-1]["swap"] < losses[0]["swap"] - 0.01
    assert all(p.grad is None for p in encoder.parameters())  # no stale gradients for PPO to clip/reduce


def test_tf32_matmul_is_set_inside_the_block_only() -> None:
    matmul = torch.backends.cuda.matmul
    before = matmul.fp32_precision
    with tf32_matmul(True):
        assert matmul.fp32_precision == "tf32"
    assert matmul.fp32_precision == before
    with tf32_matmul(False):
        assert matmul.fp32_precision == before
    with pytest.raises(RuntimeError), tf32_matmul(True):
        raise RuntimeError("restored on errors too")
    assert matmul.fp32_precision == before


def test_sinkhorn_codes_have_balanced_marginals() -> None:
    torch.manual_seed(0)
    scores = (
        torch.nn.functional.normalize(torch.randn(512, 16), dim=-1)
        @ torch.nn.functional.normalize(torch.randn(32, 16), dim=-1).T
    )
    codes = sinkhorn_knopp(scores, eps=0.05, iterations=3)
    assert codes.shape == (512, 32) and (codes >= 0).all()
    torch.testing.assert_close(codes.sum(dim=1), torch.ones(512))  # each sample: a distribution
    # Three rounds balance the prototypes roughly (within 50% of B/K here, about half the spread of a plain
    # softmax) ...
    per_prototype = codes.sum(dim=0)
    softmax_use = torch.softmax(scores / 0.05, dim=-1).sum(dim=0)
    assert torch.allclose(per_prototype, torch.full((32,), 512 / 32), rtol=0.5)
    assert per_prototype.std() < 0.6 * softmax_use.std()
    # ... and the iteration converges to exactly equal use
    converged = sinkhorn_knopp(scores, eps=0.05, iterations=200).sum(dim=0)
    torch.testing.assert_close(converged, torch.full((32,), 512 / 32), rtol=1e-3, atol=1e-3)
    assert not codes.requires_grad


def test_encoder_is_not_in_ppo_optimizer() -> None:
    env = FakeEnv()
    alg = make_runner(env, small_cfg(), None).alg
    assert isinstance(alg, HIOPPO)
    in_optimizer = {id(p) for group in alg.optimizer.param_groups for p in group["params"]}
    encoder = {id(p) for p in alg.encoder.parameters()}
    policy = {id(p) for p in alg.actor.parameters()} - encoder
    assert encoder and not encoder & in_optimizer
    assert policy <= in_optimizer and {id(p) for p in alg.critic.parameters()} <= in_optimizer
    assert {id(p) for group in alg.encoder.optimizer.param_groups for p in group["params"]} == encoder
    assert all(k.startswith("encoder.") for k in alg.actor.state_dict() if "prototypes" in k or "target" in k)


def test_returns_and_advantages_match_hand_computed_gae() -> None:
    env = FakeEnv(num_envs=2)
    cfg = TrainConfig(
        ppo=PPOConfig(gamma=0.5, lam=0.5), runner=RunnerConfig(num_steps_per_env=3, console="quiet")
    )
    alg = make_runner(env, cfg, None).alg
    last = alg.critic.mlp[-1]
    with torch.no_grad():  # V(s) = 1 everywhere
        last.weight.zero_()
        last.bias.fill_(1.0)
    rewards = torch.tensor([[1.0, 1.0], [1.0, 2.0], [1.0, 3.0]])
    dones = torch.tensor([[False, False], [False, True], [False, False]])
    time_outs = dones.clone()  # env 1 times out at step 1: r += gamma * V = 2.5
    obs = env.get_observations()
    targets = []
    for step in range(3):
        alg.act(obs)
        target = torch.randn(2, env._critic().shape[-1])
        targets.append(target[:, : FRAME + 3])
        extras = {"time_outs": time_outs[step], "critic_pre_reset": target}
        alg.process_env_step(obs, rewards[step], dones[step], extras)
    alg.compute_returns(obs)
    # Hand-computed GAE, gamma = lambda = 0.5, V = 1 (see the rollout above):
    #   env 0: deltas 0.5 each; A2 = 0.5, A1 = 0.5 + 0.25 * 0.5 = 0.625, A0 = 0.5 + 0.25 * 0.625 = 0.65625
    #   env 1: A2 = 3 + 0.5 - 1 = 2.5; step 1 is terminal with r = 2.5: A1 = 1.5; A0 = 0.5 + 0.25 * 1.5 =
    # 0.875
    expected_returns = torch.tensor([[1.65625, 1.875], [1.625, 2.5], [1.5, 3.5]])
    torch.testing.assert_close(alg.storage.returns.squeeze(-1), expected_returns)
    advantages = expected_returns - 1.0
    normalised = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    torch.testing.assert_close(alg.storage.advantages.squeeze(-1), normalised)
    torch.testing.assert_close(alg.storage.observations[HIO_TARGET_KEY], torch.stack(targets))


def test_ppo_update_sees_the_encoder_output_that_sampled_the_actions() -> None:
    """The encoder trains between mini-batches; PPO's ratio and KL still start from the sampling policy."""
    env = FakeEnv()
    alg = make_runner(env, small_cfg(), None).alg
    collect_rollout(alg, env, steps=8)
    encoder_before = [p.detach().clone() for p in alg.encoder.parameters()]

    def kl_to_sampling(batch: RolloutStorage.Batch, observations: TensorDict) -> torch.Tensor:
        with torch.no_grad():
            alg.actor(observations, stochastic_output=True)
            return alg.actor.get_kl_divergence(
                batch.old_distribution_params, alg.actor.output_distribution_params
            )

    kls, recomputed_kls = [], []
    for batch in alg.storage.mini_batch_generator(2, 3):  # each batch first takes an encoder step
        kls.append(kl_to_sampling(batch, batch.observations))
        recomputed_kls.append(kl_to_sampling(batch, batch.observations.exclude(HIO_CODE_KEY)))
    assert any(not torch.equal(a, b) for a, b in zip(encoder_before, alg.encoder.parameters(), strict=True))
    assert max(kl.abs().max().item() for kl in kls) < 1e-6
    assert recomputed_kls[-1].mean().item() > 1e-6  # re-encoding would have shifted the distribution


@pytest.mark.parametrize("encoder_lr", [1e-3, 0.0])
def test_encoder_drift_kl_measures_the_encoder_steps(encoder_lr: float) -> None:
    env = FakeEnv()
    cfg = TrainConfig(hio=HIOConfig(learning_rate=encoder_lr), runner=small_cfg().runner)
    alg = make_runner(env, cfg, None).alg
    collect_rollout(alg, env, steps=8)
    drift = alg.update()["hio_drift_kl"]
    if encoder_lr > 0.0:
        assert drift > 1e-7
    else:  # a frozen encoder gives the recorded code back: no drift at all
        assert drift == pytest.approx(0.0, abs=1e-9)


def test_encoder_steps_at_ppo_rate_unless_given_its_own() -> None:
    """By default the encoder's Adam takes PPO's current rate (HIMLoco), so that a fine-tune at a low PPO
    rate does not move the policy through the encoder faster than through its own steps."""
    drifts = {}
    for encoder_lr, ppo_lr in ((None, 1e-5), (None, 3e-4), (1e-3, 1e-5)):
        env = FakeEnv()
        ppo = PPOConfig(learning_rate=ppo_lr, schedule="fixed")
        cfg = TrainConfig(ppo=ppo, hio=HIOConfig(learning_rate=encoder_lr), runner=small_cfg().runner)
        alg = make_runner(env, cfg, None).alg
        collect_rollout(alg, env, steps=8)
        drifts[encoder_lr, ppo_lr] = alg.update()["hio_drift_kl"]
        rates = {group["lr"] for group in alg.encoder.optimizer.param_groups}
        assert rates == {ppo_lr if encoder_lr is None else encoder_lr}
    assert drifts[None, 1e-5] < 0.1 * drifts[1e-3, 1e-5]


def _distributed_worker(rank: int, world_size: int, port: int, out_dir: str) -> None:
    """One rank of a two-process CPU (gloo) PPO update; reports its encoder and policy parameters."""
    import os

    import torch.distributed as dist

    from legged_thermal.learning.rsl_cfg import make_train_cfg, observation_layout

    os.environ |= {"MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port)}
    dist.init_process_group("gloo", rank=rank, world_size=world_size)
    try:
        torch.manual_seed(rank)  # different initial weights and rollouts on each rank
        env = FakeEnv(num_envs=8, seed=rank)
        cfg = make_train_cfg(small_cfg(), observation_layout(env))
        cfg["multi_gpu"] = {"global_rank": rank, "local_rank": rank, "world_size": world_size}
        alg = HIOPPO.construct_algorithm(env.get_observations(), env, cfg, "cpu")
        alg.broadcast_parameters()
        obs = env.get_observations()
        for _ in range(cfg["num_steps_per_env"]):
            with torch.inference_mode():
                obs, rewards, dones, extras = env.step(alg.act(obs))
                alg.process_env_step(obs, rewards, dones, extras)
        alg.compute_returns(obs)
        alg.update()
        torch.save(alg.actor.state_dict(), Path(out_dir) / f"rank{rank}.pt")
    finally:
        dist.destroy_process_group()


def test_multi_process_update_keeps_encoder_in_sync(tmp_path: Path) -> None:
    """rsl-rl's distributed path (WORLD_SIZE > 1), gloo on CPU: ranks see different data, weights agree."""
    import socket

    import torch.multiprocessing as mp

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    context = mp.get_context("spawn")
    processes = [
        context.Process(target=_distributed_worker, args=(r, 2, port, str(tmp_path))) for r in range(2)
    ]
    for p in processes:
        p.start()
    for p in processes:
        p.join(timeout=180)
        assert p.exitcode == 0
    results = [torch.load(tmp_path / f"rank{r}.pt") for r in range(2)]
    for key, value in results[0].items():
        torch.testing.assert_close(results[1][key], value, msg=f"{key} differs between ranks")
    assert any(k.startswith("encoder.") for k in results[0])


def test_plain_mlp_actor_when_hio_disabled(tmp_path: Path) -> None:
    env = FakeEnv()
    cfg = TrainConfig(hio=HIOConfig(enabled=False), runner=small_cfg(max_iterations=1).runner)
    result = train(env, cfg, tmp_path, export_spec=env.policy_spec())
    module, spec = load_exported_policy(result.policy, env.policy_spec())
    assert not spec["has_encoder"]
    history = torch.randn(4, HISTORY * FRAME)
    with torch.no_grad():
        expected = result.runner.alg.get_policy()(TensorDict({"policy": history}, batch_size=[4]))
    torch.testing.assert_close(module(history), expected)
    make_runner(env, cfg, None).load(result.checkpoint)


def test_the_encoder_sizes_come_from_the_env_observations() -> None:
    """frame_dim and history_length from the ``policy`` group and ``env.observations``, the velocity scale
    from ``env.observations.lin_vel_scale``: no copy of them in the training config."""
    from dataclasses import replace

    from legged_thermal.learning.rsl_cfg import ObservationLayout, observation_layout

    env = FakeEnv()
    assert observation_layout(env) == ObservationLayout(FRAME, HISTORY, 2.0)
    actor = make_runner(env, small_cfg(), None).alg.actor
    assert (actor.frame_dim, actor.history_length, actor.velocity_obs_scale) == (FRAME, HISTORY, 2.0)
    observations = replace(env.cfg.env.observations, history_length=5, lin_vel_scale=4.0)
    env.cfg = replace(env.cfg, env=replace(env.cfg.env, observations=observations))
    with pytest.raises(
        ValueError, match=r"342 entries, not a whole number of frames for env.observations.history_length = 5"
    ):
        observation_layout(env)
    env.history = torch.zeros(env.num_envs, 5, FRAME)
    env.cfg = replace(env.cfg, seed=7)
    runner = make_runner(env, small_cfg(), None)
    assert runner.alg.actor.history_length == 5 and runner.alg.actor.velocity_obs_scale == 4.0
    assert torch.initial_seed() == 7  # the task's seed, the only one
