"""The reward manager: weights, dt scaling, per-term episode sums and logging of the active terms."""

from __future__ import annotations

from collections.abc import Mapping

import torch

from legged_thermal.masks import masked_mean
from legged_thermal.rewards.base import REWARD_TERMS, RewardParams, RewardTerm, StepData


class RewardManager:
    """Sums the active (non-zero weight) reward terms of a config table.

    The weighted values of all terms live in one (terms, N) tensor, so that the total, the episode sums
    and the logged means take one operation each rather than one per term.

    Args:
        table: term name -> params (the ``rewards`` table of the task config).
        num_envs: number of envs.
        dt: control period [s]; every term is scaled by weight * dt.
        device: torch device of the buffers.
        only_positive: clip the step's total at zero before the ``after_clip`` terms (the termination
            penalty) are added, as legged_gym's ``only_positive_rewards`` does: a robot then never gains by
            ending its episode early to escape penalties.
    """

    def __init__(
        self,
        table: Mapping[str, RewardParams],
        num_envs: int,
        dt: float,
        device: torch.device,
        only_positive: bool = False,
    ):
        self.dt = dt
        self.only_positive = only_positive
        self.terms: dict[str, RewardTerm] = {
            name: REWARD_TERMS.get(name)(params) for name, params in table.items() if params.weight != 0.0
        }
        self.names = list(self.terms)
        self._weight_dt = torch.tensor(
            [[term.params.weight * dt] for term in self.terms.values()], device=device
        ).reshape(len(self.names), 1)
        self._scale = self._weight_dt.clone()
        ramps = [term.params.weight_ramp_steps for term in self.terms.values()]
        self._ramp_end = max((end for _, end in ramps), default=0)
        self._ramped = torch.tensor([end > 0 for _, end in ramps], device=device).reshape(-1, 1)
        self._ramp_start = torch.tensor([float(start) for start, _ in ramps], device=device).reshape(-1, 1)
        self._ramp_length = torch.tensor(
            [float(max(end - start, 1)) for start, end in ramps], device=device
        ).reshape(-1, 1)
        self._ramp_step: int | None = None
        self._after_clip = torch.tensor(
            [term.after_clip for term in self.terms.values()], dtype=torch.bool, device=device
        )
        self._values = torch.zeros(len(self.names), num_envs, device=device)
        self._sums = torch.zeros(len(self.names), num_envs, device=device)
        self._episode_means = torch.zeros(len(self.names), device=device)

    @property
    def last_values(self) -> dict[str, torch.Tensor]:
        """This step's weighted value (N,) of each term."""
        return dict(zip(self.names, self._values, strict=True))

    @property
    def episode_sums(self) -> dict[str, torch.Tensor]:
        """Each term's weighted sum (N,) over the current episodes."""
        return dict(zip(self.names, self._sums, strict=True))

    def set_step(self, step: int) -> None:
        """Apply the terms' weight curricula (``weight_ramp_steps``) at control step ``step``.

        Computed on the device from the step number (no host-to-device copy), and only while a ramp is
        still running: from the last ramp's end on, the scale stays at the full weights.
        """
        at_full = self._ramp_step is not None and min(step, self._ramp_step) >= self._ramp_end
        if self._ramp_end == 0 or step == self._ramp_step or at_full:
            return
        self._ramp_step = step
        progress = ((step - self._ramp_start) / self._ramp_length).clamp(0.0, 1.0)
        torch.mul(self._weight_dt, torch.where(self._ramped, progress, 1.0), out=self._scale)

    def compute(self, data: StepData) -> torch.Tensor:
        """The total reward (N,) of this step; the weighted terms are kept in ``last_values``."""
        if self.terms:  # one copy into the (terms, N) buffer rather than one per term
            torch.stack([term(data) for term in self.terms.values()], out=self._values)
        self._values *= self._scale
        self._sums += self._values
        if not self.only_positive:
            return self._values.sum(dim=0)
        late = self._after_clip[:, None]
        total = torch.where(late, 0.0, self._values).sum(dim=0).clamp(min=0.0)
        return total + torch.where(late, self._values, 0.0).sum(dim=0)

    def step_means(self) -> dict[str, torch.Tensor]:
        """Mean over envs of each weighted term this step, as ``reward/<name>``."""
        means = self._values.mean(dim=1).unbind()  # one operation for all terms, not one each
        return {f"reward/{name}": mean for name, mean in zip(self.names, means, strict=True)}

    def reset(self, env_mask: torch.Tensor, episode_length_s: float) -> dict[str, torch.Tensor]:
        """Zero the sums of the envs in ``env_mask`` (N,) bool and return their means per second of
        episode, for logging.

        Without a host sync: in a step in which no env is reset, the means are those of the last step in
        which some were (0 before the first), never the NaN of an empty mean.
        """
        self._episode_means = masked_mean(self._sums.T, env_mask, self._episode_means)
        self._sums.masked_fill_(env_mask, 0.0)
        for term in self.terms.values():
            term.reset(env_mask)
        means = (self._episode_means / episode_length_s).unbind()
        return {f"episode_reward/{name}": mean for name, mean in zip(self.names, means, strict=True)}

    def table(self) -> str:
        """A printable table of the active terms and their weights."""
        rows = []
        for name, term in self.terms.items():
            start, end = term.params.weight_ramp_steps
            ramp = f"  (from 0 at step {start} to full at step {end})" if end > 0 else ""
            rows.append(f"  {name:<24} {term.params.weight:>10g}{ramp}")
        return "reward terms (key, weight):\n" + "\n".join(rows)
