"""The a1_thermal environment on the CPU: layout, scales, partial resets, randomisation, every task."""

from __future__ import annotations

import pytest
import torch

from legged_thermal.config import ConfigError, build
from legged_thermal.envs.config import TaskConfig
from legged_thermal.envs.randomisation import RANDOMISATION_TERMS
from legged_thermal.envs.tasks import TASKS

NUM_ENVS = 4


def task_config(task: str, *overrides: str) -> TaskConfig:
    return build(TaskConfig, TASKS.get(task).files(), [f"env.num_envs={NUM_ENVS}", *overrides])


@pytest.fixture(scope="module")
def env():
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    return A1ThermalEnv(task_config("a1_thermal"), device="cpu")


def test_task_files_set_the_paper_weights() -> None:
    thermal, baseline = task_config("a1_thermal"), task_config("a1_baseline")
    weights = {name: p.weight for name, p in thermal.rewards.items() if p.weight != 0.0}
    assert weights == {
        "track_lin_vel_xy_exp": 1.0,
        "track_ang_vel_z_exp": 0.8,
        "lin_vel_z_l2": -2.0,
        "ang_vel_xy_l2": -0.05,
        "flat_orientation_l2": -0.2,
        "joint_acc_l2": -2.5e-7,
        "termination": -200.0,
        "base_height_l2": -1.0,
        "foot_clearance": -0.01,
        "action_rate_l2": -0.01,
        "action_smoothness_l2": -0.01,
        "motor_temperature_cbf": 0.1,  # table 2: 2.0; lowered, see the task file and docs/RESULTS.md
    }
    assert baseline.rewards["motor_temperature_cbf"].weight == 0.0
    assert thermal.env.only_positive_rewards and task_config("a1_thermal_adaptive").env.only_positive_rewards
    assert not baseline.env.only_positive_rewards  # as the shipped baseline was trained
    assert baseline.rewards["termination"] == thermal.rewards["termination"]


def test_misspelled_term_key_is_an_error() -> None:
    with pytest.raises(ConfigError, match="did you mean 'motor_temperature_cbf'"):
        task_config("a1_thermal", "rewards.motor_temperature_cfb.weight=1.0")
    with pytest.raises(ConfigError, match="did you mean 'payload_mass'"):
        task_config("a1_thermal", "randomisation.payload_mas.enabled=false")


def test_observation_layout_and_scales(env) -> None:
    obs = env.get_observations()
    assert obs["policy"].shape == (NUM_ENVS, 6 * 57)
    assert obs["critic"].shape == (NUM_ENVS, 63)
    spec = env.policy_spec()
    assert len(spec["obs_names"]) == 57 and spec["obs_names"][9] == "joint_pos/FR_hip"
    assert spec["obs_names"][33] == "motor_temperature/FR_hip"
    # The temperature block reads (round(T) - 60) * 0.1 (noise-free entries).
    reported = torch.round(env.reported_temperature)
    frame = obs["policy"][:, :57]
    assert torch.allclose(frame[:, 33:45], (reported - 60.0) * 0.1, atol=1e-5)
    assert torch.allclose(frame[:, :3], env.commands * torch.tensor([2.0, 2.0, 0.25]), atol=1e-6)
    # The critic group repeats the current frame and adds the privileged velocity and force.
    assert torch.equal(obs["critic"][:, :57], frame)
    assert torch.allclose(obs["critic"][:, 60:63], env.external_force * 0.02)


def test_step_shapes_history_and_no_nan(env) -> None:
    previous = env.get_observations()["policy"]
    for _ in range(5):
        obs, rew, dones, extras = env.step(torch.zeros(NUM_ENVS, 12))
        assert rew.shape == (NUM_ENVS,) and dones.shape == (NUM_ENVS,)
        assert not torch.isnan(obs["policy"]).any() and not torch.isnan(rew).any()
        kept = ~dones
        # History shifts by one frame per step, newest first.
        assert torch.equal(obs["policy"][kept, 57:114], previous[kept, :57])
        assert torch.equal(extras["critic_pre_reset"][kept], obs["critic"][kept])
        previous = obs["policy"]
    assert "thermal/max_temperature_C" in extras["log"] and "time_outs" in extras


def test_partial_reset_leaves_other_envs(env) -> None:
    env.step(torch.zeros(NUM_ENVS, 12))
    before_pos = env.sim.joint_pos.clone()
    before_T = env.thermal.motor_temperature.clone()
    env.reset_envs(torch.tensor([1]))
    assert env.episode_length_buf[1] == 0
    assert torch.equal(env.sim.joint_pos[[0, 2, 3]], before_pos[[0, 2, 3]])
    assert torch.equal(env.thermal.motor_temperature[[0, 2, 3]], before_T[[0, 2, 3]])


def test_randomisation_samples_in_range_and_reaches_its_target(env) -> None:
    ids = torch.arange(NUM_ENVS)
    env.randomisation.apply("reset", env, ids)
    env.randomisation.apply("startup", env, ids)
    samples = env.randomisation.last_samples
    for name in RANDOMISATION_TERMS.names():
        lo, hi = env.cfg.randomisation[name].range
        assert samples[name].min() >= lo and samples[name].max() <= hi, name
    assert torch.equal(env.payload_mass, samples["payload_mass"])
    assert torch.equal(env.external_force, samples["external_force"])
    assert torch.allclose(env.reset_joint_pos, env.default_joint_pos * samples["initial_joint_positions"])
    env.reset_envs(ids)  # the reset-mode terms sampled again inside; their values reach the thermal state
    T0 = env.randomisation.last_samples["initial_motor_temperature"]
    assert torch.allclose(env.thermal.motor_temperature, T0)
    assert torch.allclose(env.thermal.ambient, env.randomisation.last_samples["ambient_temperature"])


@pytest.mark.parametrize("task", TASKS.names())
def test_every_task_creates_resets_and_steps(task: str) -> None:
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    env = A1ThermalEnv(task_config(task, "env.num_envs=2"), device="cpu")
    for _ in range(3):
        obs, rew, _, _ = env.step(torch.randn(2, 12))
    assert torch.isfinite(obs["policy"]).all() and torch.isfinite(rew).all()


def test_randomisation_curriculum_grows_ranges_from_nominal(env) -> None:
    ids = torch.arange(NUM_ENVS)
    try:
        env.randomisation.set_curriculum(0.0)
        env.randomisation.apply("reset", env, ids)
        samples = env.randomisation.last_samples
        assert torch.all(samples["external_force"] == 0.0)
        assert torch.all(samples["motor_strength"] == 1.0) and torch.all(samples["system_delay"] == 0.0)
        assert samples["initial_motor_temperature"].max() > 45.0  # no nominal: always the full range
        env.randomisation.apply("startup", env, ids)
        assert samples["payload_mass"].max() > 0.0  # startup samples once: always the full range
        env.randomisation.set_curriculum(0.5)
        env.randomisation.apply("reset", env, ids)
        assert samples["external_force"].abs().max() <= 15.0
        assert samples["motor_strength"].min() >= 0.9 and samples["motor_strength"].max() <= 1.1
    finally:
        env.randomisation.set_curriculum(1.0)


def test_air_time_is_reported_at_touchdown(env) -> None:
    for _ in range(30):  # the robots drop from the spawn height onto their feet
        env.step(torch.zeros(NUM_ENVS, 12))
    env.last_foot_contact[:] = False
    env.foot_air_time[:] = 0.3
    contact, swing = env._update_air_time()
    assert contact.any()
    assert torch.allclose(swing[contact], torch.full_like(swing[contact], 0.3 + env.dt))
    assert torch.all(swing[~contact] == 0.0)


def test_randomisation_reaches_the_simulator(env) -> None:
    """Payload, external force and delay samples are the values in the simulator afterwards."""
    ids = torch.arange(NUM_ENVS)
    nominal_mass = env.sim.total_mass - env.payload_mass
    env.randomisation.apply("startup", env, ids)
    env.randomisation.apply("reset", env, ids)
    samples = env.randomisation.last_samples
    assert torch.allclose(env.sim.total_mass, nominal_mass + samples["payload_mass"], atol=1e-4)
    assert torch.allclose(env.sim.external_force_w, samples["external_force"])
    assert torch.equal(env.sim._delay_t.long().cpu(), samples["system_delay"].long())


def test_interval_terms_sample_at_startup_and_on_their_period() -> None:
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    cfg = task_config(
        "a1_thermal",
        'randomisation.payload_mass.mode="interval"',
        "randomisation.payload_mass.interval_s=0.1",
    )
    env = A1ThermalEnv(cfg, device="cpu")
    first = env.payload_mass.clone()
    assert (first > 0.0).all()  # sampled at startup, not left at the nominal 0 kg
    for _ in range(round(0.1 / env.dt)):
        env.step(torch.zeros(NUM_ENVS, 12))
    assert not torch.equal(env.payload_mass, first)  # resampled for every env after interval_s
