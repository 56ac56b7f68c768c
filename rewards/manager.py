"""The reward manager: weights, dt scaling, per-term episode sums and logging of the active terms."""

from __future__ import annotations

from collections.abc import Mapping

import torch

from legged_thermal.rewards.base import REWARD_TERMS, RewardParams, RewardTerm, StepData


class RewardManager:
    """Sums the active (non-zero weight) reward terms of a config table.

    Args:
        table: term name -> params (the ``rewards`` table of the task config).
        num_envs: number of envs.
        dt: control period [s]; every term is scaled by weight * dt.
        device: torch device of the episode sums.
    """

    def __init__(self, table: Mapping[str, RewardParams], num_envs: int, dt: float, device: torch.device):
        self.dt = dt
        self.terms: dict[str, RewardTerm] = {
            name: REWARD_TERMS.get(name)(params) for name, params in table.items() if params.weight != 0.0
        }
        self.episode_sums = {name: torch.zeros(num_envs, device=device) for name in self.terms}
        self.last_values: dict[str, torch.Tensor] = {}

    def compute(self, data: StepData) -> torch.Tensor:
        """The total reward (N,) of this step; the weighted terms are kept in ``last_values``."""
        total = torch.zeros_like(data.base_height)
        for name, term in self.terms.items():
            value = term(data) * (term.params.weight * self.dt)
            self.last_values[name] = value
            self.episode_sums[name] += value
            total += value
        return total

    def reset(self, env_ids: torch.Tensor, episode_length_s: float) -> dict[str, torch.Tensor]:
        """Zero the sums of ``env_ids`` and return their means per second of episode, for logging."""
        log = {}
        for name, term in self.terms.items():
            log[f"episode_reward/{name}"] = torch.mean(self.episode_sums[name][env_ids]) / episode_length_s
            self.episode_sums[name][env_ids] = 0.0
            term.reset(env_ids)
        return log

    def table(self) -> str:
        """A printable table of the active terms and their weights."""
        rows = [f"  {name:<24} {term.params.weight:>10g}" for name, term in self.terms.items()]
        return "reward terms (key, weight):\n" + "\n".join(rows)
