"""A world whose physics state becomes non-finite (a NaN joint speed, an inf trunk position) restarts
without touching the other worlds, and nothing non-finite reaches the observations, the rewards or PPO."""

from __future__ import annotations

import pytest
import torch

from legged_thermal.config import build
from legged_thermal.envs.config import TaskConfig
from legged_thermal.envs.tasks import TASKS

NUM_ENVS = 4
STATE = ("joint_pos", "joint_vel", "base_pos", "base_quat", "base_lin_vel_b", "torque_rms", "body_pos_w")
"""Simulator state compared between twins."""


def make_env(backend: str):
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    cfg = build(TaskConfig, TASKS.get("a1_thermal").files(), [f"env.num_envs={NUM_ENVS}"])
    return A1ThermalEnv(cfg, device="cpu", backend=backend)


@pytest.fixture(autouse=True)
def _in_tmp_path(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Plain MuJoCo appends its warnings of the bad state to MUJOCO_LOG.TXT in the working directory."""
    monkeypatch.chdir(tmp_path)


@pytest.mark.parametrize("backend", ["newton", "mujoco"])
def test_a_blown_up_world_restarts_and_leaves_the_others_untouched(backend: str, poison_world) -> None:
    """Twin envs take the same actions; world 1 of one twin blows up at step 3 and world 2 at step 5.
    After each step every observation, reward and the HIO target are finite; the blown-up world ends its
    episode as a time-out (not a failure) with reward 0 and a history of its first frame; the other
    worlds stay bit-identical to the twin's."""
    env, twin = make_env(backend), make_env(backend)
    actions = torch.randn(7, NUM_ENVS, 12, generator=torch.Generator().manual_seed(3))
    blow_ups = {3: 1, 5: 2}
    for step, step_actions in enumerate(actions):
        if step in blow_ups:
            poison_world(env.sim, blow_ups[step])
        obs, rewards, dones, extras = env.step(step_actions)
        twin_obs, twin_rewards, _, _ = twin.step(step_actions)
        for value in (obs["policy"], obs["critic"], extras["critic_pre_reset"], rewards):
            assert value.isfinite().all(), step
        expected = torch.zeros(NUM_ENVS, dtype=torch.bool)
        if step in blow_ups:
            expected[blow_ups[step]] = True
        assert torch.equal(extras["nonfinite"], expected), step
        assert float(extras["log"]["sim/nonfinite_resets"]) == float(expected.sum())
        others = ~expected & (env.episode_length_buf == twin.episode_length_buf)  # same episode as the twin
        for name in STATE:
            assert torch.equal(getattr(env.sim, name)[others], getattr(twin.sim, name)[others]), name
        assert torch.equal(obs["policy"][others], twin_obs["policy"][others])
        assert torch.equal(rewards[others], twin_rewards[others])
        if step in blow_ups:
            world = blow_ups[step]
            assert dones[world] and extras["time_outs"][world] and rewards[world] == 0.0
            assert env.episode_length_buf[world] == 0
            history = obs["policy"][world].view(-1, 57)
            assert torch.equal(history, history[:1].expand_as(history))  # a new episode's first frame
    assert not torch.equal(env.sim.joint_pos[1], twin.sim.joint_pos[1])  # world 1 did restart


def test_ppo_stays_finite_and_bootstraps_the_blown_up_transition(poison_world) -> None:
    """A rollout in which worlds blow up, then PPO's returns and update: every stored value, loss and
    parameter is finite, and the blown-up transition is a time-out: reward 0 + gamma * V(s), no
    bootstrap from the next state."""
    from legged_thermal.learning.config import HIOConfig, PolicyConfig, PPOConfig, RunnerConfig, TrainConfig
    from legged_thermal.learning.runner import make_runner

    env = make_env("mujoco")
    cfg = TrainConfig(
        ppo=PPOConfig(num_learning_epochs=1, num_mini_batches=2),
        hio=HIOConfig(encoder_hidden_dims=(16,)),
        policy=PolicyConfig(actor_hidden_dims=(16,), critic_hidden_dims=(16,)),
        runner=RunnerConfig(num_steps_per_env=6, console="quiet"),
    )
    alg = make_runner(env, cfg, None).alg
    blow_ups = {2: 1, 4: 3}
    obs = env.get_observations()
    with torch.inference_mode():
        for step in range(6):
            actions = alg.act(obs)
            if step in blow_ups:
                poison_world(env.sim, blow_ups[step])
            obs, rewards, dones, extras = env.step(actions)
            alg.process_env_step(obs, rewards, dones, extras)
        alg.compute_returns(obs)
    storage = alg.storage
    for step, world in blow_ups.items():
        assert storage.dones[step, world] == 1
        gamma = cfg.ppo.gamma
        assert storage.rewards[step, world] == pytest.approx(gamma * float(storage.values[step, world]))
    for name in ("rewards", "values", "returns", "advantages", "actions_log_prob"):
        assert getattr(storage, name).isfinite().all(), name
    assert all(group.isfinite().all() for group in storage.observations.values())
    losses = alg.update()
    assert all(torch.isfinite(torch.tensor(value)) for value in losses.values()), losses
    for module in (alg.actor, alg.critic):
        assert all(parameter.isfinite().all() for parameter in module.parameters())


@pytest.mark.parametrize("backend", ["newton", "mujoco"])
@pytest.mark.parametrize(
    ("field", "column", "limit"),
    [("joint_vel", 0, "runaway_ang_speed"), ("base_ang_vel_w", 2, "runaway_ang_speed")],
)
def test_a_runaway_but_finite_world_is_put_back_at_its_bound(
    backend: str, field: str, column: int, limit: str
) -> None:
    """A finite blow-up: a speed just over its bound flags the world and puts it back at rest; just under
    it, nothing happens. The guard alone, on the state as the step leaves it."""
    from legged_thermal.sim import make_sim
    from legged_thermal.sim.config import SimConfig

    cfg = SimConfig()
    sim = make_sim(backend, cfg, 3, "cpu", seed=0)
    sim.step(sim.default_joint_pos.expand(3, -1))
    bound = getattr(cfg, limit)
    for speed, flagged in ((0.99 * bound, False), (1.01 * bound, True)):
        _set_speed(sim, field, world=1, column=column, value=speed)
        _run_guard(sim)
        assert sim.nonfinite.tolist() == [False, flagged, False], speed
    assert float(sim.joint_vel[1].abs().max()) == 0.0  # put back at rest


def _set_speed(sim, field: str, world: int, column: int, value: float) -> None:
    """One speed of one world in the simulator's own state (MuJoCo: MjData; Newton: the state's view)."""
    if hasattr(sim, "datas"):  # the guard reads the tensors read from MjData
        getattr(sim, field)[world, column] = value
    elif field == "joint_vel":
        sim.joint_vel[world, column] = value
    else:  # Newton: the free joint's speeds are joint_qd[0:3] linear, [3:6] angular, in the world frame
        import warp as wp

        qd = wp.to_torch(sim.state_0.joint_qd).view(sim.num_envs, -1)
        qd[world, 3 + column] = value


def _run_guard(sim) -> None:
    if hasattr(sim, "datas"):
        sim._put_back_nonfinite_robots(torch.zeros(sim.num_envs, 12).numpy())
        sim._read_state(slice(None))
    else:
        sim._put_back_nonfinite_worlds()
