"""A tiny fake environment that follows the env contract, and the helpers the learning tests share."""

from __future__ import annotations

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.env import VecEnv
from rsl_rl.utils.logger import Logger
from tensordict import TensorDict

from legged_thermal.envs.config import TaskConfig
from legged_thermal.learning.config import RunnerConfig, TrainConfig

FRAME, HISTORY, ACTIONS = 57, 6, 12


class FakeEnv(VecEnv):
    """Random linear dynamics with the observation layout and extras of the real environment."""

    def __init__(
        self, num_envs: int = 16, device: str = "cpu", seed: int = 0, max_episode_length: int = 30
    ) -> None:
        self.num_envs, self.num_actions, self.device = num_envs, ACTIONS, device
        self.cfg = TaskConfig()  # the runner reads seed and env.observations (history of HISTORY frames)
        self.max_episode_length = max_episode_length
        self.generator = torch.Generator(device=device).manual_seed(seed)
        self.mix = torch.randn(ACTIONS, FRAME, generator=self.generator, device=device) * 0.1
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long, device=device)
        self.history = torch.zeros(num_envs, HISTORY, FRAME, device=device)
        self.velocity = torch.zeros(num_envs, 3, device=device)
        self.force = torch.zeros(num_envs, 3, device=device)

    def policy_spec(self) -> dict:
        return {
            "obs_frame_dim": FRAME,
            "history_length": HISTORY,
            "num_actions": ACTIONS,
            "obs_names": [f"o{i}" for i in range(FRAME)],
            "action_scale": 0.25,
            "pd_gains": {"kp": 20.0, "kd": 0.5},
        }

    def _critic(self) -> torch.Tensor:
        velocity = self.cfg.env.observations.lin_vel_scale * self.velocity  # in observation units
        return torch.cat([self.history[:, 0], velocity, self.force], dim=-1)

    def get_observations(self) -> TensorDict:
        policy = self.history.reshape(self.num_envs, -1).clone()
        return TensorDict(
            {"policy": policy, "critic": self._critic()}, batch_size=[self.num_envs], device=self.device
        )

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        noise = torch.randn(self.num_envs, FRAME, generator=self.generator, device=self.device)
        frame = torch.tanh(actions.clamp(-3, 3) @ self.mix + 0.5 * self.history[:, 0] + 0.1 * noise)
        self.velocity = (
            frame[:, :3] * 0.5
        )  # the velocity is observable from the frame: the encoder can learn it
        self.history = torch.cat([frame[:, None], self.history[:, :-1]], dim=1)
        self.episode_length_buf += 1
        critic_pre_reset = self._critic()
        rewards = -0.01 * actions.square().sum(-1) + frame[:, 0]
        terminated = torch.rand(self.num_envs, generator=self.generator, device=self.device) < 0.02
        time_outs = self.episode_length_buf >= self.max_episode_length
        dones = terminated | time_outs
        self.history[dones] = 0.0
        self.velocity[dones] = 0.0
        self.episode_length_buf[dones] = 0
        extras = {
            "time_outs": time_outs,
            "critic_pre_reset": critic_pre_reset,
            "log": {"thermal/max_temperature": 40.0 + frame[:, 5].max()},
        }
        return self.get_observations(), rewards, dones, extras


def small_cfg(max_iterations: int = 2, **runner: object) -> TrainConfig:
    settings = {"num_steps_per_env": 8, "save_interval": 1, "console": "quiet"} | runner
    return TrainConfig(runner=RunnerConfig(max_iterations=max_iterations, **settings))


def collect_rollout(alg: PPO, env: VecEnv, steps: int, *, logger: Logger | None = None) -> None:
    """Fill the rollout storage as rsl-rl's runner does (the ``logger``'s bookkeeping too, if given), and
    compute the returns."""
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(steps):
            actions = alg.act(obs)
            obs, rewards, dones, extras = env.step(actions)
            alg.process_env_step(obs, rewards, dones, extras)
            if logger is not None:
                logger.process_env_step(rewards, dones, extras)
        alg.compute_returns(obs)
