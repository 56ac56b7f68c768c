"""The a1_thermal environment on the CPU: layout, scales, partial resets, randomisation, every task."""

from __future__ import annotations

from pathlib import Path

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


def test_turning_fraction_turns_in_place() -> None:
    """Every command of turning_fraction 1 turns in place: no planar part, yaw rates across the range."""
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    overrides = ("env.num_envs=64", 'sim.terrain="plane"', "env.commands.turning_fraction=1.0")
    env = A1ThermalEnv(
        task_config("a1_thermal", *overrides, "env.commands.standing_fraction=0.0"), device="cpu"
    )
    env._resample_commands(torch.ones(env.num_envs, dtype=torch.bool))
    low, high = env.cfg.env.commands.ang_vel_yaw
    assert torch.all(env.commands[:, :2] == 0.0)
    assert torch.all((env.commands[:, 2] >= low) & (env.commands[:, 2] <= high))
    assert float(env.commands[:, 2].abs().max()) > 0.5 * high
    with pytest.raises(ConfigError, match="turning_fraction"):
        task_config("a1_thermal", "env.commands.turning_fraction=1.5")


def test_task_files_set_the_paper_weights_and_the_recipe() -> None:
    """Table 2's weights but for the recipe's documented deviations (envs/tasks/a1_thermal.toml)."""
    thermal, baseline = task_config("a1_thermal"), task_config("a1_baseline")
    weights = {name: p.weight for name, p in thermal.rewards.items() if p.weight != 0.0}
    assert weights == {
        "track_lin_vel_xy_exp": 2.0,  # table 2: 1.0
        "feet_air_time": 1.0,  # not in table 2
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
        "motor_temperature_cbf": 0.04,  # table 2: 2.0; lowered, see the task file and docs/RESULTS.md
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


def test_barrier_temperatures_live_in_env_thermal_barrier() -> None:
    from legged_thermal.thermal.cbf import CBFConfig

    assert task_config("a1_thermal").env.thermal.barrier == CBFConfig()
    assert task_config("a1_thermal_adaptive").env.thermal.barrier == CBFConfig(t_clip_min=35.0)
    for old in ("rewards.motor_temperature_cbf.t_clip_max=70.0", "env.thermal.t_max=60.0"):
        with pytest.raises(ConfigError, match=f"unknown config key '{old.split('=')[0]}'"):
            task_config("a1_thermal", old)
    with pytest.raises(
        ConfigError,
        match=r"^env\.thermal\.barrier: CBFConfig needs t_clip_min <= t_max < t_clip_max \[C\], "
        r"got t_clip_min=55\.0, t_max=60\.0, t_clip_max=58\.0$",
    ):
        task_config("a1_thermal", "env.thermal.barrier.t_clip_max=58.0")


def test_a_barrier_margin_leaves_the_protection_temperature() -> None:
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    plain = A1ThermalEnv(task_config("a1_thermal"), device="cpu")
    env = A1ThermalEnv(task_config("a1_thermal", "env.thermal.barrier.margin=2.0"), device="cpu")
    assert env.thermal.cbf.margin == 2.0 and env.policy_spec()["t_max_C"] == 60.0
    assert env.gamma_T == plain.gamma_T  # eq. 8 of the unshifted band


def test_gamma_T_follows_the_task_barrier() -> None:
    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.thermal.heat import constant_heat

    default = A1ThermalEnv(task_config("a1_thermal", "env.num_envs=1"), device="cpu", backend="mujoco")
    cfg = task_config("a1_thermal", "env.num_envs=1", "env.thermal.barrier.t_clip_max=70.0")
    env = A1ThermalEnv(cfg, device="cpu", backend="mujoco")
    assert env.thermal.cbf == cfg.env.thermal.barrier
    # eq. 8 by hand: every node at T_clip^max = 70 C, ambient 25 C, constant heat, zero torque
    A, B = env.thermal.matrices()
    params = env.thermal.params
    x_clip = torch.full((params.num_states,), 70.0, dtype=torch.float64)
    u0 = torch.cat([constant_heat(params), torch.tensor([25.0], dtype=torch.float64)])
    rate = ((A @ x_clip + B @ u0 - x_clip) / env.dt * 60.0)[:12]  # dT0/dt [K/min]
    assert env.gamma_T == pytest.approx(float((-rate).min()) / (70.0 - 60.0), rel=1e-9)
    assert default.gamma_T == pytest.approx(0.370, abs=5e-4)  # docs/RESULTS.md, the paper's band
    assert env.gamma_T < 0.6 * default.gamma_T  # a wider band above T_max: a gentler barrier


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


def test_policy_spec_reads_its_device_constants_once(env, monkeypatch: pytest.MonkeyPatch) -> None:
    """The mirror loss asks for the spec twice per mini-batch: after the first call it reads nothing from
    the device, gives the same values, and hands out lists that the caller may change."""
    first = env.policy_spec()
    assert first["obs_offset"] == env.frame_builder.offset.tolist()
    assert first["default_joint_pos"] == env.default_joint_pos.tolist()
    first["obs_scale"][0] = 1e9
    monkeypatch.setattr(torch.Tensor, "tolist", lambda *a: pytest.fail("policy_spec read the device"))
    again = env.policy_spec()
    monkeypatch.undo()
    assert again["obs_scale"] == env.frame_builder.scale.tolist()
    assert {k: v for k, v in again.items() if k != "obs_scale"} == {
        k: v for k, v in first.items() if k != "obs_scale"
    }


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
    assert float(extras["log"]["sim/contact_overflow"]) == 0.0  # the capacities fit the task's terrain


def test_the_yaw_rate_bias_is_the_signed_mean_yaw_error(env) -> None:
    env.commands[:, 2] = torch.linspace(-0.6, 0.2, NUM_ENVS)  # mean -0.2 rad/s
    _, _, dones, extras = env.step(torch.zeros(NUM_ENVS, 12))
    assert not dones.any()
    yaw_rate = env.sim.base_ang_vel_b[:, 2]
    bias = float(extras["log"]["tracking/yaw_rate_bias"])
    assert bias == pytest.approx(float(yaw_rate.mean()) + 0.2, abs=1e-5)
    assert bias > 0.1  # robots that barely turn, commanded to the right on average: biased to the left


def test_the_training_tasks_walk_on_the_heightfield() -> None:
    for task in ("a1_thermal", "a1_baseline", "a1_thermal_adaptive"):
        sim = task_config(task).sim
        assert (sim.terrain, sim.height_noise, sim.max_slope) == ("heightfield", 0.02, 0.02), task


def test_partial_reset_leaves_other_envs(env) -> None:
    env.step(torch.zeros(NUM_ENVS, 12))
    before_pos = env.sim.joint_pos.clone()
    before_T = env.thermal.motor_temperature.clone()
    env.reset_envs(torch.tensor([False, True, False, False]))
    assert env.episode_length_buf[1] == 0
    assert torch.equal(env.sim.joint_pos[[0, 2, 3]], before_pos[[0, 2, 3]])
    assert torch.equal(env.thermal.motor_temperature[[0, 2, 3]], before_T[[0, 2, 3]])


def test_randomisation_samples_in_range_and_reaches_its_target(env) -> None:
    ids = env.all_envs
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


def test_thermal_terms_reach_the_network(env) -> None:
    """The thermal terms' samples (startup mode) are the network's factors; every env has its own (A, B),
    and gamma_T is the nominal network's."""
    from legged_thermal.thermal import ThermalNetwork

    env.randomisation.apply("startup", env, env.all_envs)
    samples = env.randomisation.last_samples
    for factor in ("joule_scale", "driver_power_scale", "capacitance_scale", "ambient_resistance_scale"):
        assert torch.equal(env.thermal.env_parameters[factor], samples[f"thermal_{factor}"].double()), factor
    env.step(torch.zeros(NUM_ENVS, 12))
    assert env.thermal._A_minus_I_T.shape == (NUM_ENVS, 13, 13)
    assert env.gamma_T == ThermalNetwork(env.thermal.params, 1, "cpu", cbf=env.thermal.cbf).gamma_T


@pytest.mark.parametrize("task", TASKS.names())
def test_every_task_creates_resets_and_steps(task: str) -> None:
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    env = A1ThermalEnv(task_config(task, "env.num_envs=2"), device="cpu")
    for _ in range(3):
        obs, rew, _, _ = env.step(torch.randn(2, 12))
    assert torch.isfinite(obs["policy"]).all() and torch.isfinite(rew).all()


def test_randomisation_curriculum_grows_ranges_from_nominal(env) -> None:
    ids = env.all_envs
    try:
        env.randomisation.set_curriculum(0.0)
        env.randomisation.apply("reset", env, ids)
        samples = env.randomisation.last_samples
        assert torch.all(samples["external_force"] == 0.0)
        assert torch.all(samples["motor_strength"] == 1.0) and torch.all(samples["system_delay"] == 0.0)
        assert samples["initial_motor_temperature"].max() > 45.0  # no nominal: always the full range
        env.randomisation.apply("startup", env, ids)
        # startup samples once: always the full range (the task resamples the payload on an interval)
        assert samples["thermal_joule_scale"].min() < 0.9 or samples["thermal_joule_scale"].max() > 1.1
        env.randomisation.set_curriculum(0.5)
        env.randomisation.apply("reset", env, ids)
        assert samples["external_force"].abs().max() <= 15.0
        assert samples["motor_strength"].min() >= 0.9 and samples["motor_strength"].max() <= 1.1
    finally:
        env.randomisation.set_curriculum(1.0)


def test_reward_weight_ramp_follows_the_env_step_counter() -> None:
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    cfg = task_config(
        "a1_thermal",
        "rewards.motor_temperature_cbf.weight_ramp_steps=[100, 200]",
        "randomisation.ambient_temperature.range=[60.0, 60.0]",  # the motors cannot cool fast enough
    )
    env = A1ThermalEnv(cfg, device="cpu")
    env.thermal.temperature[:, :12] = 70.0  # above T_max: violated unless the motors cool fast enough
    env.step(torch.zeros(NUM_ENVS, 12))
    assert torch.all(env.reward_manager.last_values["motor_temperature_cbf"] == 0.0)
    env.common_step_counter = 199  # the step makes it 200: the end of the ramp
    env.thermal.temperature[:, :12] = 70.0
    env.step(torch.zeros(NUM_ENVS, 12))
    assert torch.all(env.reward_manager.last_values["motor_temperature_cbf"] < 0.0)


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
    """Payload, external force, delay and joint samples are the values in the simulator afterwards."""
    ids = env.all_envs
    nominal_mass = env.sim.total_mass - env.payload_mass
    env.randomisation.apply("startup", env, ids)
    env.randomisation.apply("reset", env, ids)
    samples = env.randomisation.last_samples
    assert torch.allclose(env.sim.total_mass, nominal_mass + samples["payload_mass"], atol=1e-4)
    assert torch.allclose(env.sim.external_force_w, samples["external_force"])
    assert torch.equal(env.sim._delay_t.long().cpu(), samples["system_delay"].long())
    assert torch.equal(env.sim._joint_params.kp_scale, samples["pd_gain_scale"][:, 0])
    env.step(torch.zeros(NUM_ENVS, 12))  # the solver takes the joint edits at the next step
    friction = torch.as_tensor(env.sim.solver.mjw_model.dof_frictionloss.numpy()[:, 6:])
    assert torch.equal(friction, samples["joint_friction"])


def test_interval_terms_sample_at_startup_and_on_their_period() -> None:
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    cfg = task_config(
        "a1_thermal",
        'randomisation.payload_mass.mode="interval"',
        "randomisation.payload_mass.interval_s=0.1",
        "env.randomisation_ramp_steps=0",  # no curriculum: the full range from the start
    )
    env = A1ThermalEnv(cfg, device="cpu")
    first = env.payload_mass.clone()
    assert (first > 0.0).all()  # sampled at startup, not left at the nominal 0 kg
    for _ in range(round(0.1 / env.dt)):
        env.step(torch.zeros(NUM_ENVS, 12))
    assert not torch.equal(env.payload_mass, first)  # resampled for every env after interval_s


def state_rows(env) -> dict[str, torch.Tensor]:
    """Every per-env buffer a reset writes, leading dimension N, cloned."""
    sim, thermal = env.sim, env.thermal
    return {
        name: value.clone()
        for name, value in {
            "joint_q": sim._jq,
            "joint_qd": sim._jqd,
            "body_pos_w": sim.body_pos_w,
            "foot_pos_w": sim.foot_pos_w,
            "base_lin_vel_b": sim.base_lin_vel_b,
            "projected_gravity_b": sim.projected_gravity_b,
            "torque_rms": sim.torque_rms,
            "target_history": sim._history_t.transpose(0, 1),
            "motor_strength": sim._strength_t,
            "action_delay": sim._delay_t,
            "external_force_w": sim.external_force_w,
            "temperature": thermal.temperature,
            "dTdt": thermal.dTdt,
            "reported_temperature": env.reported_temperature,
            "episode_length": env.episode_length_buf,
            "commands": env.commands,
            "actions": env.actions,
            "prev_actions": env.prev_actions,
            "foot_air_time": env.foot_air_time,
            "last_foot_contact": env.last_foot_contact,
            "reset_joint_pos": env.reset_joint_pos,
            "reward_sums": env.reward_manager._sums.T,
        }.items()
    }


def test_masked_reset_equals_resetting_every_env_in_its_rows_and_leaves_the_others() -> None:
    """Two twin envs (same seed, same steps): a reset of a random mask in one writes, in the masked rows,
    exactly what a reset of every env writes in the other (the terms sample for every env either way),
    and leaves the other rows bit-identical."""
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    twins = [A1ThermalEnv(task_config("a1_thermal"), device="cpu") for _ in range(2)]
    actions = torch.randn(6, NUM_ENVS, 12, generator=torch.Generator().manual_seed(5))
    for twin in twins:
        for step_actions in actions:
            twin.step(step_actions)
    partial, full = twins
    mask = torch.rand(NUM_ENVS, generator=torch.Generator().manual_seed(6)) < 0.5
    mask[:2] = torch.tensor([True, False])  # at least one env reset and one kept
    before = state_rows(partial)
    partial.reset_envs(mask)
    full.reset_envs(full.all_envs)
    after, reference = state_rows(partial), state_rows(full)
    for name, value in after.items():
        assert torch.equal(value[mask], reference[name][mask]), name
        assert torch.equal(value[~mask], before[name][~mask]), name
    assert torch.all(after["episode_length"][mask] == 0) and torch.all(after["actions"][mask] == 0.0)


def test_step_without_and_with_every_env_done() -> None:
    """No env done: the episode log repeats the last values (finite, no empty-mean NaN); every env done:
    all reset in the same step, each history filled with its first frame."""
    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    env = A1ThermalEnv(task_config("a1_thermal"), device="cpu")
    env.episode_length_buf[:] = 3
    _, _, dones, extras = env.step(torch.zeros(NUM_ENVS, 12))
    assert not dones.any()
    log = extras["log"]
    assert all(torch.isfinite(value).all() for value in log.values())
    assert float(log["episode/length_s"]) == 0.0  # the construction's reset: nothing ended yet
    assert torch.all(env.episode_length_buf == 4)

    env.episode_length_buf[:] = env.max_episode_length - 1
    sums = env.reward_manager._sums.clone()
    obs, _, dones, extras = env.step(torch.zeros(NUM_ENVS, 12))
    assert dones.all() and extras["time_outs"].all()
    log = extras["log"]
    assert float(log["episode/length_s"]) == pytest.approx(env.max_episode_length * env.dt)
    last = env.reward_manager.last_values
    for i, name in enumerate(env.reward_manager.names):
        expected = (sums[i] + last[name]).mean() / env.cfg.env.episode_length_s
        assert float(log[f"episode_reward/{name}"]) == pytest.approx(float(expected), rel=1e-5), name
    assert torch.all(env.episode_length_buf == 0) and torch.all(env.reward_manager._sums == 0.0)
    history = obs["policy"].view(NUM_ENVS, -1, 57)
    assert torch.equal(history, history[:, :1].expand_as(history))
    assert torch.equal(obs["critic"][:, :57], history[:, 0])
    assert not torch.equal(extras["critic_pre_reset"], obs["critic"])  # the pre-reset state is kept


@pytest.mark.parametrize("backend", ["newton", "mujoco"])
def test_step_makes_no_host_sync(
    backend: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path, poison_world
) -> None:
    """No tensor-to-host read (``nonzero``, ``item``, ``bool(t)`` ...) in a step, resets included, nor in
    putting back a world whose state became non-finite: on a GPU each would wait for the device. The Newton
    backend also copies no Warp array to the host."""
    import warp as wp

    from legged_thermal.envs.a1_thermal import A1ThermalEnv

    cfg = task_config("a1_thermal", 'randomisation.payload_mass.mode="reset"')
    env = A1ThermalEnv(cfg, device="cpu", backend=backend)
    env.episode_length_buf[:2] = env.max_episode_length - 2  # envs 0 and 1 time out in the second step
    env.step(torch.zeros(NUM_ENVS, 12))  # first-call work (lazy buffers) outside the check
    poison_world(env.sim, 2)  # env 2 blows up in the second step
    monkeypatch.chdir(tmp_path)  # plain MuJoCo writes its warning to MUJOCO_LOG.TXT there

    def host_sync(*args, **kwargs):
        raise AssertionError("host sync in env.step")

    def without_mask_indexing(index_op):
        def checked(tensor, index, *value):
            items = index if isinstance(index, tuple) else (index,)
            if any(isinstance(i, torch.Tensor) and i.dtype == torch.bool for i in items):
                raise AssertionError("boolean-mask indexing (a host sync) in env.step")
            return index_op(tensor, index, *value)

        return checked

    reads = ["nonzero", "item", "tolist", "__bool__", "__int__", "__float__", "masked_select"]
    if backend == "newton":  # the MuJoCo (C) backend reads its CPU tensors into numpy by design
        reads += ["cpu", "numpy"]
        monkeypatch.setattr(wp.array, "numpy", host_sync)
    for name in reads:
        monkeypatch.setattr(torch.Tensor, name, host_sync)
    for name in ("__getitem__", "__setitem__"):
        monkeypatch.setattr(torch.Tensor, name, without_mask_indexing(getattr(torch.Tensor, name)))
    monkeypatch.setattr(torch, "nonzero", host_sync)
    obs, _, dones, extras = env.step(torch.zeros(NUM_ENVS, 12))
    monkeypatch.undo()
    assert dones.tolist() == [True, True, True, False]
    assert extras["nonfinite"].tolist() == [False, False, True, False]
    assert env.episode_length_buf.tolist() == [0, 0, 0, 2]
    assert obs["policy"].isfinite().all() and obs["critic"].isfinite().all()
