"""The rsl-rl-lib 5.5.1 code that legged_thermal repeats because rsl-rl has no hook for it: the one module
that writes rsl-rl's private state or copies its methods.

Each function or class here follows one rsl-rl method, named in its docstring. :data:`MIRRORED` holds a hash
of the source of every such method, and of the methods whose exact behaviour the package relies on;
``tests/test_rsl_mirror.py`` fails when the installed rsl-rl's source of one of them changes, so that an
upgrade cannot make a copy diverge silently (read the new source, update the copy here, then the hash:
:func:`source_hash`).

- :func:`step_means_on_host`: the means ``Logger.log`` takes of the env's log extras, read in one copy.
- :class:`DeferredEpisodeStats`: ``Logger.process_env_step``'s episode bookkeeping without a host read per
  env step; it writes the logger's buffers (:data:`LOGGER_BUFFERS`, checked by :func:`check_logger`).
- :func:`flat_rollout` and :func:`mini_batch_indices`: the data and the order of
  ``RolloutStorage.mini_batch_generator``, for an update that gathers its mini-batches on the device.
- :func:`ppo_mini_batch_step`: the body of ``PPO.update``'s mini-batch loop as a function of tensors, with
  :func:`adaptive_learning_rate` (its KL rule on a 0-d tensor) and :func:`symmetry_mirror_loss`
  (``Symmetry.compute_loss``); :func:`ppo_loss_names` and :func:`update_normalizers` (the rest of
  ``PPO.update``). The graph update (:mod:`legged_thermal.learning.graph_update`) is built from them: rsl-rl's
  loop reads the KL and every loss to the host per mini-batch, which a CUDA graph cannot replay.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from importlib.metadata import version
from typing import Any

import torch
import torch.nn.functional as F
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from rsl_rl.storage import RolloutStorage
from rsl_rl.utils.logger import Logger
from tensordict import TensorDict
from torch import nn

MIRRORED = {
    "rsl_rl.utils.logger:Logger.process_env_step": "3c4b8127c499e37c",
    "rsl_rl.utils.logger:Logger.log": "9aa0ff5e695fc49a",
    "rsl_rl.storage.rollout_storage:RolloutStorage.mini_batch_generator": "756bc69b9fc7dcac",
    "rsl_rl.algorithms.ppo:PPO.update": "70ae0e38b5fc39e2",
    "rsl_rl.extensions.symmetry:Symmetry.augment_batch": "1b9a50cdbf59ed15",
    "rsl_rl.extensions.symmetry:Symmetry.compute_loss": "0eecb2ae2f6b7007",
    "rsl_rl.runners.on_policy_runner:OnPolicyRunner.learn": "720da89d7960cd6c",
    "rsl_rl.runners.on_policy_runner:OnPolicyRunner.save": "5bfbf5b0708c1f15",
    "rsl_rl.runners.on_policy_runner:OnPolicyRunner.load": "b8267f0d9c5d35bf",
}
""":func:`source_hash` of each rsl-rl-lib 5.5.1 method that this module copies, and of those the package
relies on: ``OnPolicyRunner.learn`` (per iteration it calls ``act``, ``env.step``, ``process_env_step`` and
the logger's ``process_env_step`` ``num_steps_per_env`` times, the steps that
:class:`~legged_thermal.learning.graph_rollout.GraphStepEnv` counts, and it leaves the index of the last
iteration run, which the runner's resume corrects) and ``OnPolicyRunner.save`` and ``load`` (replaced by the
runner's atomic, checked checkpoints with the same keys)."""


def source_hash(name: str) -> str:
    """The first 16 hex digits of the SHA-256 of the installed source of ``name``
    (``"module:Class.method"``)."""
    module, _, qualname = name.partition(":")
    obj: Any = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return hashlib.sha256(inspect.getsource(obj).encode()).hexdigest()[:16]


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
                f"legged_thermal.learning.rsl_mirror is written for rsl-rl-lib 5.5.1, this is "
                f"{version('rsl-rl-lib')}."
            )


class DeferredEpisodeStats:
    """``Logger.process_env_step``'s bookkeeping (without RND) for one ``Logger``: each step's episode ends
    are kept on the device and handed to the logger's buffers once, when the iteration is logged (rsl-rl
    finds them with ``nonzero()`` and copies them to the host every env step): the same episodes in the same
    order."""

    def __init__(self, logger: Logger) -> None:
        check_logger(logger)
        self.logger = logger
        self.pending: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []
        """Per env step since the last flush: (done mask, return, length) of every env, on the device."""

    def add_step(self, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        """Record one env step.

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


# ------------------------------------------------------------------------------------------- the update

OBS_PREFIX = "obs/"
"""Prefix of the observation groups among :func:`flat_rollout`'s tensors."""
LR_MIN, LR_MAX, LR_FACTOR = 1e-5, 1e-2, 1.5
"""``PPO.update``'s adaptive schedule: bounds of the rate and its factor per mini-batch."""

PolicyForward = Callable[[TensorDict], torch.Tensor]
"""Observations -> the actor's MLP output, without sampling (the actor's distribution is updated from it)."""
Augment = Callable[..., tuple[TensorDict | None, torch.Tensor | None]]
"""The symmetry extension's ``data_augmentation_func`` with its env bound: ``(obs=..., actions=...)``."""


def flat_rollout(storage: RolloutStorage) -> dict[str, torch.Tensor]:
    """The rollout that ``RolloutStorage.mini_batch_generator`` draws its mini-batches from, flattened to
    (T * N, ...): the observation groups (``obs/<group>``), ``actions``, ``values``, ``returns``,
    ``advantages``, ``old_log_prob`` and ``old_param/<i>`` (the distribution parameters)."""
    tensors = {OBS_PREFIX + name: t for name, t in storage.observations.flatten(0, 1).items()}
    tensors |= {
        "actions": storage.actions.flatten(0, 1),
        "values": storage.values.flatten(0, 1),
        "returns": storage.returns.flatten(0, 1),
        "advantages": storage.advantages.flatten(0, 1),
        "old_log_prob": storage.actions_log_prob.flatten(0, 1),
    }
    return tensors | {f"old_param/{i}": p.flatten(0, 1) for i, p in enumerate(storage.distribution_params)}


def mini_batch_indices(
    storage: RolloutStorage, num_mini_batches: int, num_epochs: int
) -> Iterator[torch.Tensor]:
    """``RolloutStorage.mini_batch_generator``'s sample order: one ``randperm`` on the device per update
    (the same generator state gives the same order), shared by the epochs, cut into ``num_mini_batches``
    index tensors (B,) per epoch."""
    size = storage.num_envs * storage.num_transitions_per_env // num_mini_batches
    indices = torch.randperm(num_mini_batches * size, requires_grad=False, device=storage.device)
    for _ in range(num_epochs):
        for i in range(num_mini_batches):
            yield indices[i * size : (i + 1) * size]


def adaptive_learning_rate(lr: torch.Tensor, kl_mean: torch.Tensor, desired_kl: float) -> torch.Tensor:
    """``PPO.update``'s adaptive learning-rate rule on the device: ``max(1e-5, lr / 1.5)`` when the mean KL
    exceeds ``2 * desired_kl``, ``min(1e-2, lr * 1.5)`` when it lies in (0, ``desired_kl / 2``), else ``lr``.

    Args:
        lr: The current rate, 0-d.
        kl_mean: Mean KL between the sampling and the current policy on the mini-batch, 0-d.
        desired_kl: The schedule's target KL.
    """
    lower = torch.clamp(lr / LR_FACTOR, min=LR_MIN)
    higher = torch.clamp(lr * LR_FACTOR, max=LR_MAX)
    grow = (kl_mean < desired_kl / 2.0) & (kl_mean > 0.0)
    return torch.where(kl_mean > desired_kl * 2.0, lower, torch.where(grow, higher, lr))


def ppo_loss_names(alg: PPO) -> list[str]:
    """The keys of ``PPO.update``'s loss dict (without RND), in its order."""
    return ["value", "surrogate", "entropy", *(["symmetry"] * (alg.symmetry is not None))]


def ppo_mini_batch_step(
    alg: PPO,
    obs: TensorDict,
    batch: dict[str, torch.Tensor],
    *,
    actor: MLPModel,
    critic: MLPModel,
    policy_forward: PolicyForward,
    augment: Augment | None,
    lr: torch.Tensor,
) -> list[torch.Tensor]:
    """One mini-batch of ``PPO.update`` (feed-forward models, no RND, one process) with nothing read to the
    host: the adaptive rate follows the KL in ``lr`` (which the optimiser reads), and the losses are returned
    as 0-d tensors in :func:`ppo_loss_names` order.

    Unlike rsl-rl's, the forward pass does not sample the actor (rsl-rl draws actions it never uses), so the
    step consumes no random numbers, and the mirror loss reuses that forward's means on the originals.

    Args:
        alg: The algorithm (its hyper-parameters, optimiser and symmetry extension).
        obs: The mini-batch's observations (B).
        batch: The mini-batch of :func:`flat_rollout`'s tensors (B, ...).
        actor: The actor (not a compiled wrapper).
        critic: The critic (not a compiled wrapper).
        policy_forward: See :data:`PolicyForward`.
        augment: The symmetry extension's augmentation (None without symmetry).
        lr: PPO's learning rate, 0-d; updated in place by the adaptive schedule.
    """
    sym = alg.symmetry
    size = obs.batch_size[0]
    actions, old_log_prob = batch["actions"], batch["old_log_prob"]
    values_old, advantages, returns = batch["values"], batch["advantages"], batch["returns"]
    old_params = tuple(batch[f"old_param/{i}"] for i in range(len(alg.storage.distribution_params)))
    if alg.normalize_advantage_per_mini_batch:
        with torch.no_grad():
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    if sym is not None and sym.use_data_augmentation:  # Symmetry.augment_batch
        obs, actions = augment(obs=obs, actions=actions)
        copies = obs.batch_size[0] // size
        old_log_prob, values_old, advantages, returns = (
            t.repeat(copies, 1) for t in (old_log_prob, values_old, advantages, returns)
        )
    device_type = torch.device(alg.device).type
    with torch.amp.autocast(
        device_type, enabled=alg.use_mixed_precision, dtype=torch.bfloat16, cache_enabled=False
    ):
        mlp_output = policy_forward(obs)
        actor.distribution.update(mlp_output)
        log_prob = actor.get_output_log_prob(actions)
        values = critic(obs)
        params = tuple(p[:size] for p in actor.output_distribution_params)
        entropy = actor.output_entropy[:size]
        if alg.desired_kl is not None and alg.schedule == "adaptive":
            with torch.no_grad():
                kl_mean = actor.get_kl_divergence(old_params, params).mean()
                lr.copy_(adaptive_learning_rate(lr, kl_mean, alg.desired_kl))
        ratio = torch.exp(log_prob - torch.squeeze(old_log_prob))
        advantages = torch.squeeze(advantages)
        clipped_ratio = torch.clamp(ratio, 1.0 - alg.clip_param, 1.0 + alg.clip_param)
        surrogate_loss = torch.max(-advantages * ratio, -advantages * clipped_ratio).mean()
        if alg.use_clipped_value_loss:
            value_clipped = values_old + (values - values_old).clamp(-alg.clip_param, alg.clip_param)
            value_losses = (values - returns).pow(2)
            value_loss = torch.max(value_losses, (value_clipped - returns).pow(2)).mean()
        else:
            value_loss = (returns - values).pow(2).mean()
        loss = surrogate_loss + alg.value_loss_coef * value_loss - alg.entropy_coef * entropy.mean()
        losses = [value_loss, surrogate_loss, entropy.mean()]
        if sym is not None:
            mirror_loss = symmetry_mirror_loss(
                actor, policy_forward, augment, obs, mlp_output, size, sym.use_data_augmentation
            )
            if sym.use_mirror_loss:
                loss = loss + sym.mirror_loss_coeff * mirror_loss
            losses.append(mirror_loss)
    alg.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    nn.utils.clip_grad_norm_(actor.parameters(), alg.max_grad_norm)
    nn.utils.clip_grad_norm_(critic.parameters(), alg.max_grad_norm)
    alg.optimizer.step()
    return [value.detach() for value in losses]


def symmetry_mirror_loss(
    actor: MLPModel,
    policy_forward: PolicyForward,
    augment: Augment,
    obs: TensorDict,
    mlp_output: torch.Tensor,
    size: int,
    augmented: bool,
) -> torch.Tensor:
    """``Symmetry.compute_loss``: the MSE between the actor's mean actions on the mirrored observations and
    the mirrored mean actions on the originals (the first ``size`` rows). The originals' means are those of
    ``mlp_output`` (the PPO forward's), where rsl-rl runs the actor on them a second time.

    Args:
        actor: The actor (its distribution gives the means).
        policy_forward: See :data:`PolicyForward`.
        augment: The symmetry extension's augmentation.
        obs: The mini-batch's observations, with the mirrored rows appended when ``augmented``.
        mlp_output: The actor's MLP output on ``obs``.
        size: Rows of the original mini-batch.
        augmented: ``obs`` holds the mirrored rows already (data augmentation on).
    """
    mean = actor.distribution.deterministic_output(mlp_output)
    if augmented:
        mirrored_mean = mean[size:]
    else:
        mirrored_obs = augment(obs=obs)[0][size:]
        mirrored_mean = actor.distribution.deterministic_output(policy_forward(mirrored_obs))
    target = augment(actions=mean[:size].detach())[1][size:]
    return F.mse_loss(mirrored_mean, target.detach())


def update_normalizers(actor: MLPModel, critic: MLPModel, storage: RolloutStorage) -> None:
    """``PPO.update``'s last step before the loss means: the observation normalisers see the rollout."""
    observations = storage.observations.flatten(0, 1)
    actor.update_normalization(observations)
    critic.update_normalization(observations)


def step_means_on_host(ep_extras: Sequence[dict], device: str | torch.device) -> dict[str, torch.Tensor]:
    """The means that rsl-rl's ``Logger.log`` takes of the env ``log`` extras of an iteration's steps, read to
    the host in one copy: per key (in rsl-rl's order), ``torch.mean`` of every step's value concatenated onto
    an empty float tensor on ``device``, as rsl-rl computes it; each mean comes back as a 0-d CPU tensor of
    its dtype, whose mean as one step is the same value. rsl-rl's own loop concatenates one step at a time
    and reads each key's mean to the host for each use (the writers, the console text): on a GPU three syncs
    per key.

    Args:
        ep_extras: The logger's ``ep_extras``: one dict per env step, scalars or tensors by key.
        device: The logger's device.
    """
    keys = list(dict.fromkeys(key for step in ep_extras for key in step))
    means = []
    for key in keys:
        parts = [torch.tensor([], device=device)]
        for step in ep_extras:
            if key in step:
                value = step[key] if isinstance(step[key], torch.Tensor) else torch.Tensor([step[key]])
                parts.append((value.unsqueeze(0) if value.dim() == 0 else value).to(device))
        means.append(torch.mean(torch.cat(parts)))
    if not means:
        return {}
    host = torch.stack([mean.double() for mean in means]).cpu()  # float64 holds every float dtype exactly
    return {key: host[i].to(mean.dtype) for i, (key, mean) in enumerate(zip(keys, means, strict=True))}
