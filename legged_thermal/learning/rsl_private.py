"""The one place that uses rsl-rl-lib's private state: the episode buffers of its ``Logger`` (5.5.1).

rsl-rl's ``Logger.process_env_step`` finds the finished episodes with ``nonzero()`` and copies their return
and length to the host every env step, which makes the GPU wait for the host 24 times an iteration.
:class:`DeferredEpisodeStats` does the same bookkeeping with each step's ends kept on the device, and hands
them to the same buffers once, when the iteration is logged: the same episodes in the same order. rsl-rl
has no public hook for this, so it writes the logger attributes named in :data:`LOGGER_BUFFERS`;
:func:`check_logger` (run when the statistics are attached, and by the tests) fails naming the attribute
if an rsl-rl release renames or retypes one.
"""

from __future__ import annotations

from collections import deque
from importlib.metadata import version

import torch
from rsl_rl.utils.logger import Logger

LOGGER_BUFFERS: dict[str, type] = {
    "ep_extras": list,
    "rewbuffer": deque,
    "lenbuffer": deque,
    "cur_reward_sum": torch.Tensor,
    "cur_episode_length": torch.Tensor,
}
"""rsl-rl ``Logger`` attributes written here, and their types: the env ``log`` extras of each step, the
returns and lengths of the last 100 episodes, and every env's running return and length (N,)."""


def check_logger(logger: Logger) -> None:
    """Raise if ``logger`` lacks one of :data:`LOGGER_BUFFERS` or it has another type."""
    for name, kind in LOGGER_BUFFERS.items():
        value = getattr(logger, name, None)
        if not isinstance(value, kind):
            found = "missing" if value is None else f"a {type(value).__name__}"
            raise RuntimeError(
                f"rsl-rl's Logger.{name} is {found}, expected a {kind.__name__}: "
                f"legged_thermal.learning.rsl_private is written for rsl-rl-lib 5.5.1, this is "
                f"{version('rsl-rl-lib')}."
            )


class DeferredEpisodeStats:
    """rsl-rl's per-step episode bookkeeping for one ``Logger``, without a host sync per step."""

    def __init__(self, logger: Logger) -> None:
        check_logger(logger)
        self.logger = logger
        self.pending: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []
        """Per env step since the last flush: (done mask, return, length) of every env, on the device."""

    def add_step(self, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        """What rsl-rl's ``process_env_step`` does without RND, keeping the finished episodes on the device.

        Args:
            rewards: Rewards of this step, shape (N,).
            dones: Episode ends of this step, shape (N,), > 0 where an episode ended.
            extras: The env's extras; its ``episode`` or else its ``log`` entry is kept for logging.
        """
        logger = self.logger
        if "episode" in extras:
            logger.ep_extras.append(extras["episode"])
        elif "log" in extras:
            logger.ep_extras.append(extras["log"])
        logger.cur_reward_sum += rewards
        logger.cur_episode_length += 1
        done = dones > 0
        self.pending.append((done, logger.cur_reward_sum.clone(), logger.cur_episode_length.clone()))
        logger.cur_reward_sum.masked_fill_(done, 0.0)
        logger.cur_episode_length.masked_fill_(done, 0.0)

    def flush(self) -> None:
        """Move the finished episodes into rsl-rl's buffers (one host copy)."""
        if not self.pending:
            return
        done, returns, lengths = (torch.stack(column) for column in zip(*self.pending, strict=True))
        self.pending.clear()
        self.logger.rewbuffer.extend(returns[done].cpu().tolist())  # step-major, env order: as rsl-rl adds
        self.logger.lenbuffer.extend(lengths[done].cpu().tolist())
