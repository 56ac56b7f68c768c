"""The A1 thermal-aware locomotion environment (paper section III): an rsl-rl ``VecEnv``.

One control step (50 Hz): actions -> joint targets -> 4 PD substeps in the simulator (which also
accumulates each joint's RMS torque) -> one step of the thermal network fed by the RMS torques ->
terminations and reward terms -> resets of the envs that are done -> observations.

The resets are masked: every step runs them with the (N,) bool mask of the done envs, which may select
none, so that the step never waits for the GPU to say how many envs are done (no host sync).

A world whose physics state became non-finite (a solver blow-up) comes back from the simulator in the
nominal pose, flagged in ``sim.nonfinite`` (:mod:`legged_thermal.sim.nonfinite`); its episode ends as a
time-out, so that PPO bootstraps it with the critic's value of its last finite observation and the
blow-up enters no return, advantage or loss; its reward of that step is 0, and it restarts with the
done envs. ``extras["nonfinite"]`` has the mask, the ``sim/nonfinite_resets`` log their count.

Observation groups:

- ``policy`` (N, 6 * 57): the last 6 proprioceptive frames o_t, newest first (paper eq. 5);
- ``critic`` (N, 63): o_t, the privileged base linear velocity (3) and external force (3).

o_t = command (3), base angular velocity (3), projected gravity (3), joint positions relative to the
default pose (12), joint velocities (12), reported motor temperatures (12), previous action (12): the
blocks of :data:`~legged_thermal.sim.observation.OBSERVATION_TABLE`, read by
:data:`~legged_thermal.envs.observations.SIM_READERS`.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from legged_thermal.envs.config import TaskConfig, ThermalEnvConfig
from legged_thermal.envs.observations import FrameBuilder
from legged_thermal.envs.randomisation import RandomisationManager
from legged_thermal.masks import assign_rows, masked_mean
from legged_thermal.rewards import RewardManager, StepData
from legged_thermal.sim import make_sim
from legged_thermal.sim.config import FAST_TRUNK_MPS
from legged_thermal.sim.observation import FirstOrderLag, quantise
from legged_thermal.sim.rotations import quat_rotate_inverse
from legged_thermal.thermal import ThermalNetwork


def make_thermal_network(
    cfg: ThermalEnvConfig, num_envs: int, device: str | torch.device, *, dt: float
) -> ThermalNetwork:
    """The thermal network of a task's ``env.thermal`` (its parameter file and Joule coefficient), stepped
    every ``dt`` [s]; also the emulated robot's (:mod:`legged_thermal.deploy.emulated_robot`)."""
    return ThermalNetwork(cfg.load_params(), num_envs, device, dt=dt, cbf=cfg.barrier)


class A1ThermalEnv(VecEnv):
    """Batched A1 robots with a whole-body thermal network; see the module docstring.

    Args:
        cfg: the resolved task config.
        device: ``cuda``, ``cuda:N`` or ``cpu``.
        num_envs: overrides ``cfg.env.num_envs``.
        backend: ``newton`` (batched, Warp) or ``mujoco`` (plain MuJoCo on the CPU, one model per env:
            the sim-to-sim check, and fast CPU evaluations).
    """

    def __init__(
        self, cfg: TaskConfig, *, device: str, num_envs: int | None = None, backend: str = "newton"
    ) -> None:
        self.cfg = cfg
        env_cfg = cfg.env
        self.num_envs = num_envs or env_cfg.num_envs
        self.sim = make_sim(backend, cfg.sim, self.num_envs, device, seed=cfg.seed)
        self.num_joints = len(self.sim.joint_names)
        self.num_actions = self.num_joints
        self.device = self.sim.device
        self.dt = cfg.sim.control_dt
        self.max_episode_length = math.ceil(env_cfg.episode_length_s / self.dt)
        self.t_max = env_cfg.thermal.barrier.t_max

        self.thermal = make_thermal_network(env_cfg.thermal, self.num_envs, self.device, dt=self.dt)
        self.gamma_T = float(self.thermal.gamma_T)

        self.reward_manager = RewardManager(
            cfg.rewards, self.num_envs, self.dt, self.device, only_positive=cfg.env.only_positive_rewards
        )
        self.randomisation = RandomisationManager(cfg.randomisation, self.device, cfg.seed, self.dt)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(cfg.seed)

        n, dev, joints = self.num_envs, self.device, self.num_joints
        self.all_envs = torch.ones(n, dtype=torch.bool, device=dev)
        """(N,) bool mask selecting every env."""
        self.default_joint_pos = self.sim.default_joint_pos.to(dev)
        self.frame_builder = FrameBuilder(env_cfg.observations, self.default_joint_pos, dev)
        """o_t from :data:`~legged_thermal.sim.observation.OBSERVATION_TABLE`."""
        self.frame_dim = self.frame_builder.frame_dim
        """Entries of o_t (57 for the A1)."""
        self.temperature_sensor = FirstOrderLag(env_cfg.observations.temperature_lag_s, self.dt)
        """The lag of the robots' temperature reading."""
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=dev)
        self.common_step_counter = 0
        """Control steps taken by every env since the start of training (drives the curriculum)."""
        self.actions = torch.zeros(n, joints, device=dev)
        self.joint_targets = self.default_joint_pos.repeat(n, 1)
        self.prev_actions = torch.zeros(n, joints, device=dev)
        self.prev_prev_actions = torch.zeros(n, joints, device=dev)
        self.last_joint_vel = torch.zeros(n, joints, device=dev)
        self.foot_air_time = torch.zeros(n, 4, device=dev)
        self.last_foot_contact = torch.zeros(n, 4, dtype=torch.bool, device=dev)
        self.commands = torch.zeros(n, 3, device=dev)
        self.resting = torch.zeros(n, dtype=torch.bool, device=dev)
        """(N,) bool: robots lying down on purpose (a governor's rest, set in place by the evaluation): a low
        trunk and trunk or thigh contact do not end their episodes, a tilt still does."""
        self.reported_temperature = torch.zeros(n, joints, device=dev)
        self.history = torch.zeros(n, env_cfg.observations.history_length, self.frame_dim, device=dev)
        # State written by the randomisation terms (nominal values when a term is disabled).
        self.payload_mass = torch.zeros(n, device=dev)
        self.com_offset = torch.zeros(n, 3, device=dev)
        self.external_force = torch.zeros(n, 3, device=dev)
        self.reset_joint_pos = self.default_joint_pos.repeat(n, 1)
        self.reset_motor_temperature = torch.full(
            (n, joints), env_cfg.thermal.initial_temperature, device=dev
        )
        self.reset_ambient = torch.full((n,), env_cfg.thermal.ambient, device=dev)

        c = env_cfg.commands  # on the device once: a host-to-device copy each step would stall the GPU
        self._command_ranges = torch.tensor([c.lin_vel_x, c.lin_vel_y, c.ang_vel_yaw], device=dev)
        self._curriculum = torch.zeros((), device=dev)
        """The randomisation curriculum's progress (0-d, for the log)."""
        self._update_curriculum()
        self._episode_length_s = torch.zeros((), device=dev)
        self.randomisation.apply("startup", self, self.all_envs)
        self.reset_envs(self.all_envs)
        frame = self._frame()
        self.history[:] = frame.unsqueeze(1)
        self.critic_obs = self._critic(frame)
        self.extras: dict[str, Any] = {}
        self._spec_host: dict[str, list] | None = None
        """:meth:`policy_spec`'s lists of device constants, read to the host at its first call."""

    # ----------------------------------------------------------------------------------------- VecEnv API

    def get_observations(self) -> TensorDict:
        """The ``policy`` (N, 342) and ``critic`` (N, 63) groups."""
        return TensorDict(
            {"policy": self.history.flatten(1), "critic": self.critic_obs}, batch_size=[self.num_envs]
        )

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """One control step; see the module docstring.

        It is :meth:`apply_actions`, the simulator's step, :meth:`read_physics` (the non-finite worlds,
        :meth:`step_thermal` and the episode clocks), :meth:`advance_clocks` and :meth:`finish_step` in
        turn: the pieces that :mod:`legged_thermal.learning.graph_rollout` captures as CUDA graphs (all but
        the simulator's, which has its own graph, and the clocks, which run on the host).
        """
        self.apply_actions(actions)
        self.sim.step(self.joint_targets)
        physics = self.read_physics()
        self.advance_clocks()
        return self.finish_step(physics)

    def apply_actions(self, actions: torch.Tensor) -> None:
        """Keep the previous actions, clip the new ones and set the joint targets (device work only)."""
        env_cfg = self.cfg.env
        self.prev_prev_actions.copy_(self.prev_actions)
        self.prev_actions.copy_(self.actions)
        self.actions.copy_(torch.clamp(actions, -env_cfg.action_clip, env_cfg.action_clip))
        self.joint_targets = self.default_joint_pos + env_cfg.action_scale * self.actions

    def read_physics(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The device work right after the simulator's step: keep its non-finite worlds, :meth:`step_thermal`
        and count the step in every episode. Returns (motor temperature, dT/dt, non-finite worlds) for
        :meth:`finish_step`."""
        nonfinite = self.sim.nonfinite.clone()  # the simulator's buffer, overwritten by the next step
        temperature, dTdt = self.step_thermal()
        self.episode_length_buf += 1
        return temperature, dTdt, nonfinite

    def step_thermal(self) -> tuple[torch.Tensor, torch.Tensor]:
        """One step of the thermal network, driven by the simulator's RMS torques and joint speeds of the
        control step just simulated, and the robots' temperature reading after it.

        Returns:
            Motor temperature [C] and its rate dT/dt [K/s], (N, joints) each.
        """
        temperature, dTdt = self.thermal.step(self.sim.torque_rms, torch.abs(self.sim.joint_vel))
        self._update_reported_temperature(temperature)
        return temperature, dTdt

    def advance_clocks(self) -> None:
        """The host's part of a step: the step counter, the curricula that follow it and the interval
        randomisation (whose terms run when due, before :meth:`finish_step`)."""
        self.common_step_counter += 1
        self._update_curriculum()
        self.randomisation.step(self)

    def finish_step(
        self, physics: tuple[torch.Tensor, torch.Tensor, torch.Tensor]
    ) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Commands, terminations, rewards, resets and observations of the step (device work only).

        Args:
            physics: What :meth:`read_physics` returned.

        Returns:
            ``step()``'s (observations, rewards, dones, extras).
        """
        temperature, dTdt, nonfinite = physics
        self._resample_commands(self._command_due())

        terminated = self._terminated() & ~nonfinite
        time_outs = (self.episode_length_buf >= self.max_episode_length) | nonfinite
        data = self._step_data(temperature, dTdt, terminated)
        rewards = torch.where(nonfinite, 0.0, self.reward_manager.compute(data))
        self.last_joint_vel.copy_(self.sim.joint_vel)

        frame = self._frame()
        critic_pre_reset = self._critic(frame)
        dones = terminated | time_outs
        log = self._step_log(data)
        log["sim/nonfinite_resets"] = nonfinite.sum().float()
        log.update(self.reset_envs(dones))
        frame = torch.where(dones.unsqueeze(1), self._frame(), frame)
        newest = frame.unsqueeze(1)
        # Newest frame first; a new episode's history is its first frame throughout.
        self.history = torch.where(
            dones.view(-1, 1, 1), newest, torch.cat([newest, self.history[:, :-1]], dim=1)
        )
        self.critic_obs = self._critic(frame)
        self.extras = {
            "time_outs": time_outs,
            "nonfinite": nonfinite,
            "log": log,
            "critic_pre_reset": critic_pre_reset,
        }
        return self.get_observations(), rewards, dones, self.extras

    # ------------------------------------------------------------------------------------------ resets

    def reset_envs(self, env_mask: torch.Tensor) -> dict[str, torch.Tensor]:
        """Start new episodes for the envs in ``env_mask`` (N,) bool, which may select none; returns episode
        statistics for logging (see :meth:`RewardManager.reset`). Runs without a host sync."""
        env_cfg = self.cfg.env
        log = self.reward_manager.reset(env_mask, env_cfg.episode_length_s)
        length_s = self.episode_length_buf.float() * self.dt
        self._episode_length_s = masked_mean(length_s, env_mask, self._episode_length_s)
        log["episode/length_s"] = self._episode_length_s
        assign_rows(self.reset_joint_pos, env_mask, self.default_joint_pos)
        self.reset_motor_temperature.masked_fill_(env_mask.unsqueeze(1), env_cfg.thermal.initial_temperature)
        self.reset_ambient.masked_fill_(env_mask, env_cfg.thermal.ambient)
        self.randomisation.apply("reset", self, env_mask)
        log.update(self.randomisation.log())  # the samples change only at resets and intervals
        log["randomisation/curriculum"] = self._curriculum.clone()  # on the device: no copy to capture
        lo, hi = self.sim.joint_limits[:, 0], self.sim.joint_limits[:, 1]
        joint_pos = torch.clamp(self.reset_joint_pos, lo, hi)
        joint_vel = torch.zeros_like(joint_pos)
        self.sim.reset_envs(env_mask, joint_pos, joint_vel)
        self.thermal.reset(env_mask, self.reset_motor_temperature, self.reset_ambient)
        assign_rows(self.reported_temperature, env_mask, self.reset_motor_temperature)
        self.episode_length_buf.masked_fill_(env_mask, 0)
        per_env = env_mask.unsqueeze(1)
        for buffer in (self.actions, self.prev_actions, self.prev_prev_actions, self.foot_air_time):
            buffer.masked_fill_(per_env, 0.0)
        assign_rows(self.last_joint_vel, env_mask, joint_vel)
        self.last_foot_contact.masked_fill_(per_env, False)
        self.resting.masked_fill_(env_mask, False)
        self._resample_commands(env_mask)
        return log

    def _update_curriculum(self) -> None:
        ramp = self.cfg.env.randomisation_ramp_steps
        self.randomisation.set_curriculum(self.common_step_counter / ramp if ramp > 0 else 1.0)
        self._curriculum.fill_(self.randomisation.scale)
        self.reward_manager.set_step(self.common_step_counter)

    # ------------------------------------------------------------------------------------------ commands

    def _command_due(self) -> torch.Tensor:
        period = round(self.cfg.env.commands.resample_time_s / self.dt)
        if period <= 0:
            return torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        return self.episode_length_buf % period == 0

    def set_commands(self, commands: torch.Tensor) -> None:
        """Command every env (N, 3) [m/s, m/s, rad/s] from the next step on, until its next resample (a
        run-time governor's command; the evaluations resample only at resets)."""
        self.commands = commands.to(self.commands)

    def _resample_commands(self, mask: torch.Tensor) -> None:
        """New uniform commands for the envs in ``mask`` (N,) bool, without a host sync."""
        c = self.cfg.env.commands
        u = torch.rand(self.num_envs, 4, generator=self.generator, device=self.device)
        ranges = self._command_ranges
        new = ranges[:, 0] + (ranges[:, 1] - ranges[:, 0]) * u[:, :3]
        small = torch.linalg.vector_norm(new[:, :2], dim=1) < c.small_command_threshold
        new[:, :2] *= (~small).unsqueeze(1)
        if c.turning_fraction > 0.0:  # drawn only when asked, so that other tasks' streams are unchanged
            turning = (
                torch.rand(self.num_envs, generator=self.generator, device=self.device) < c.turning_fraction
            )
            new[:, :2] *= (~turning).unsqueeze(1)
        new *= (u[:, 3:] >= c.standing_fraction).float()
        self.commands = torch.where(mask.unsqueeze(1), new, self.commands)

    # --------------------------------------------------------------------------------------- step pieces

    def _update_reported_temperature(self, temperature: torch.Tensor) -> None:
        """The robot's temperature reading: a first-order lag of the true value (quantised in the frame)."""
        self.temperature_sensor.update(self.reported_temperature, temperature)

    def _update_air_time(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(contact, swing time ending with this step's touchdowns) per foot, both (N, 4)."""
        contact = self.sim.foot_contact
        settled = contact | self.last_foot_contact  # one-step filter of contact flicker (legged_gym)
        self.foot_air_time += self.dt
        touchdown = settled & (self.foot_air_time > self.dt) & ~self.last_foot_contact
        swing = self.foot_air_time * touchdown
        self.foot_air_time *= ~settled
        self.last_foot_contact = contact
        return contact, swing

    def _step_data(self, temperature: torch.Tensor, dTdt: torch.Tensor, terminated: torch.Tensor) -> StepData:
        sim = self.sim
        contact, swing = self._update_air_time()
        base_pos = sim.base_pos
        foot_rel_w = sim.foot_pos_w - base_pos.unsqueeze(1)
        quat = sim.base_quat.unsqueeze(1).expand(-1, foot_rel_w.shape[1], -1)
        return StepData(
            command=self.commands,
            base_lin_vel_b=sim.base_lin_vel_b,
            base_ang_vel_b=sim.base_ang_vel_b,
            projected_gravity_b=sim.projected_gravity_b,
            base_height=sim.base_height,
            joint_pos=sim.joint_pos,
            joint_vel=sim.joint_vel,
            joint_acc=(sim.joint_vel - self.last_joint_vel) / self.dt,
            joint_torque=sim.joint_torque,
            actions=self.actions,
            prev_actions=self.prev_actions,
            prev_prev_actions=self.prev_prev_actions,
            foot_pos_b=quat_rotate_inverse(quat, foot_rel_w),
            foot_vel_w=sim.foot_vel_w,
            foot_contact=contact,
            foot_air_time=swing,
            motor_temperature=temperature,
            motor_dTdt=dTdt,
            terminated=terminated,
            gamma_T=self.gamma_T,
            barrier=self.thermal.cbf,
        )

    def _terminated(self) -> torch.Tensor:
        """(N,) bool: the episode ends by a failure this step (not a time-out)."""
        t = self.cfg.env.terminations
        low = self.sim.base_height < t.min_base_height
        if t.contact_bodies:
            low |= self.sim.trunk_contact | self.sim.thigh_contact.any(dim=1)
        return (-self.sim.projected_gravity_b[:, 2] < t.max_tilt_cos) | (low & ~self.resting)

    def _step_log(self, data: StepData) -> dict[str, torch.Tensor]:
        temperature = data.motor_temperature
        log = self.reward_manager.step_means()
        log["thermal/max_temperature_C"] = temperature.max()
        log["thermal/mean_temperature_C"] = temperature.mean()
        log["thermal/frac_motors_above_tmax"] = (temperature > self.t_max).float().mean()
        lin_err = torch.linalg.vector_norm(data.command[:, :2] - data.base_lin_vel_b[:, :2], dim=1)
        log["tracking/lin_vel_xy_error"] = lin_err.mean()
        yaw_error = data.base_ang_vel_b[:, 2] - data.command[:, 2]
        log["tracking/ang_vel_z_error"] = yaw_error.abs().mean()
        # Signed: the yaw commands are left-right symmetric, so a policy that curves at a straight command
        # shows here while it trains (docs/RESULTS.md, "Open": a lopsided seed).
        log["tracking/yaw_rate_bias"] = yaw_error.mean()
        # The fastest trunk of the step (a robot over the simulator's runaway bound has been put back), and
        # how many robots are faster than walking.
        speed = torch.linalg.vector_norm(data.base_lin_vel_b, dim=1)
        log["tracking/max_base_speed_mps"] = speed.max()
        log["tracking/fast_trunks"] = (speed > FAST_TRUNK_MPS).sum().float()
        # 1 when the simulator dropped contacts or constraint rows this step (its mean: the fraction of
        # such steps); a device tensor, read only when the logger reads the log.
        log["sim/contact_overflow"] = (self.sim.contact_overflow != 0).any().float()
        return log

    # ----------------------------------------------------------------------------------------- observations

    def measured_temperature(self) -> torch.Tensor:
        """The motor temperatures the robot reads (N, 12) [C]: the lagged reading, quantised."""
        return quantise(self.reported_temperature, self.frame_builder.quantum("motor_temperature"))

    def _frame(self) -> torch.Tensor:
        """o_t (N, frame_dim) from the current state, scaled, with sensor noise."""
        return self.frame_builder(self, self.generator)

    def _critic(self, frame: torch.Tensor) -> torch.Tensor:
        o = self.cfg.env.observations
        return torch.cat(
            [frame, self.sim.base_lin_vel_b * o.lin_vel_scale, self.external_force * o.external_force_scale],
            dim=1,
        )

    # ----------------------------------------------------------------------------------------- telemetry

    def snapshot(self) -> dict[str, Any]:
        """The current state of every env for :class:`legged_thermal.telemetry.RobotTelemetry`."""
        sim = self.sim
        return {
            "joint_pos": sim.joint_pos,
            "joint_vel": sim.joint_vel,
            "joint_torque": sim.joint_torque,
            "joint_target": self.joint_targets,
            "motor_temperature": self.thermal.motor_temperature,
            "motor_dTdt_K_per_min": self.thermal.dTdt * 60.0,
            "overheat": self.thermal.overheat(self.t_max),
            "base_pos": sim.base_pos,
            "base_quat_xyzw": sim.base_quat,
            "base_lin_vel_b": sim.base_lin_vel_b,
            "base_ang_vel_b": sim.base_ang_vel_b,
            "command": self.commands,
            "foot_contact_force": sim.foot_contact_force,
            "body_pos_w": sim.body_pos_w,
            "body_quat_xyzw": sim.body_quat_w,
            "reward_terms": dict(self.reward_manager.last_values),
        }

    # -------------------------------------------------------------------------------------------- export

    def policy_spec(self) -> dict[str, Any]:
        """Everything needed to run the policy elsewhere; written as ``policy.json`` beside the export.

        The observation offsets and scales and the default joint positions are constants, read to the host
        once: the mirror loss asks for the spec twice per mini-batch, and each read is a sync on a GPU.
        """
        builder = self.frame_builder
        sim_cfg = self.cfg.sim
        if self._spec_host is None:
            self._spec_host = {
                "obs_offset": builder.offset.tolist(),
                "obs_scale": builder.scale.tolist(),
                "default_joint_pos": self.default_joint_pos.tolist(),
            }
        host = {key: list(values) for key, values in self._spec_host.items()}  # the caller's own lists
        return {
            "task": self.cfg.task,
            "obs_frame_dim": self.frame_dim,
            "history_length": self.cfg.env.observations.history_length,
            "history_order": "newest_first",
            "num_actions": self.num_actions,
            "obs_names": builder.table.entry_names(),
            "obs_layout": builder.table.layout(),
            "obs_offset": host["obs_offset"],
            "obs_scale": host["obs_scale"],
            "command_units": ["m/s", "m/s", "rad/s"],
            **{
                block.spec_quantum_key: builder.quantum(block.name)
                for block in builder.blocks
                if block.quantum
            },
            "joint_names": list(self.sim.joint_names),
            "default_joint_pos": host["default_joint_pos"],
            "action_scale": self.cfg.env.action_scale,
            "action_clip": self.cfg.env.action_clip,
            "target": "joint_pos = default_joint_pos + action_scale * action",
            "kp": sim_cfg.kp,
            "kd": sim_cfg.kd,
            "control_period_s": self.dt,
            "sim_dt_s": sim_cfg.sim_dt,
            "torque_limit_Nm": sim_cfg.torque_limit,
            "t_max_C": self.t_max,
        }
