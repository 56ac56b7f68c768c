"""PPO with the HIO encoder update (HIMLoco's two-stage optimisation) for rsl-rl 5.5.1.

Use it as ``algorithm: {"class_name": "legged_thermal.learning.ppo:HIOPPO", ...}`` with an
:class:`~legged_thermal.learning.models.HIOActor`. Per environment step it stores the HIO targets (next frame
and true next velocity, taken from ``extras["critic_pre_reset"]`` so that terminated envs use their pre-reset
observation) and the encoder output that the actor read (:data:`~legged_thermal.learning.models.HIO_CODE_KEY`)
as extra observation groups of the rollout storage; per PPO mini-batch it first takes one encoder step on that
mini-batch (as HIMLoco does) and then lets rsl-rl's PPO step run unchanged, on the recorded encoder output.

Multi-GPU (``WORLD_SIZE > 1``): the encoder's gradients are averaged across ranks with rsl-rl's own
``reduce_gradients_in_buckets`` before clipping, and its weights are part of the actor's state dict, which
rsl-rl broadcasts from rank 0 at the start of ``learn``. Sinkhorn codes are computed per rank on the local
mini-batch (HIMLoco does not all-reduce them either).

The same update as CUDA graphs is a subclass, :class:`~legged_thermal.learning.graph_update.GraphUpdateHIOPPO`
(``train.ppo.graph_update``).
"""

from __future__ import annotations

import contextlib
import warnings
from collections import defaultdict
from collections.abc import Callable, Generator, Iterable, Iterator
from itertools import chain

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from rsl_rl.storage import RolloutStorage
from rsl_rl.utils import reduce_gradients_in_buckets, resolve_optimizer
from tensordict import TensorDict
from torch import nn

from legged_thermal.learning.models import HIO_CODE_KEY, HIO_TARGET_KEY, HIOActor

CRITIC_PRE_RESET_KEY = "critic_pre_reset"
"""``extras`` key of the critic observation computed before this step's resets, shape (N, critic_dim)."""


@contextlib.contextmanager
def tf32_matmul(enabled: bool) -> Iterator[None]:
    """Let float32 CUDA matmuls use TF32 tensor cores inside the block (no effect on a CPU); restores the
    previous setting after it. Used around the network update only: the env's torch math (the thermal
    network's integration, whose increments are small differences of temperatures) must stay float32."""
    matmul = torch.backends.cuda.matmul
    previous = matmul.fp32_precision
    if enabled:
        matmul.fp32_precision = "tf32"
    try:
        yield
    finally:
        matmul.fp32_precision = previous


class HIORolloutStorage(RolloutStorage):
    """rsl-rl's storage with more observation groups (HIO targets and codes) and a per-mini-batch hook."""

    def __init__(self, like: RolloutStorage, extra_groups: dict[str, int]) -> None:
        """Allocate a storage of the same shape as ``like`` plus ``extra_groups``.

        Args:
            like: The storage rsl-rl built (only its sizes are used).
            extra_groups: Size of each added observation group by name.
        """
        template = like.observations[0].clone()
        for name, dim in extra_groups.items():
            template[name] = torch.zeros(like.num_envs, dim, device=like.device)
        super().__init__(
            like.training_type,
            like.num_envs,
            like.num_transitions_per_env,
            template,
            like.actions_shape,
            like.device,
        )
        self.on_mini_batch: Callable[[RolloutStorage.Batch], None] | None = None
        """Called with each mini-batch before PPO sees it."""

    def mini_batch_generator(
        self, num_mini_batches: int, num_epochs: int = 8
    ) -> Generator[RolloutStorage.Batch, None, None]:
        """rsl-rl's shuffled mini-batches, each passed to :attr:`on_mini_batch` first."""
        for batch in super().mini_batch_generator(num_mini_batches, num_epochs):
            if self.on_mini_batch is not None:
                self.on_mini_batch(batch)
            yield batch


class HIOPPO(PPO):
    """PPO whose actor contains an HIO encoder trained by its own optimiser, once per PPO mini-batch.

    ``update()`` returns rsl-rl's losses plus ``hio_vel_mse``, ``hio_swap`` (the two HIO losses),
    ``hio_vel_error_mps`` (mean L2 error of the velocity estimate [m/s]) and ``hio_drift_kl`` (how far the
    encoder's steps alone moved the policy, see :meth:`_encoder_drift_kl`); the runner logs them as
    ``Loss/<key>``.
    """

    actor: HIOActor

    def __init__(
        self,
        actor: HIOActor,
        critic: MLPModel,
        storage: RolloutStorage,
        *,
        optimizer: str = "adam",
        learning_rate: float = 0.001,
        tf32_update: bool = False,
        **kwargs,
    ) -> None:
        """Build PPO, then swap in the HIO storage and an optimiser without the encoder.

        Args:
            actor: The actor; must be an :class:`HIOActor`.
            critic: The critic (feed-forward).
            storage: rsl-rl's storage; replaced by an :class:`HIORolloutStorage` of the same size.
            optimizer: PPO optimiser name (as in rsl-rl).
            learning_rate: PPO learning rate.
            tf32_update: Run the update's float32 matmuls on TF32 tensor cores (see :func:`tf32_matmul`).
            **kwargs: Every other :class:`rsl_rl.algorithms.PPO` argument.
        """
        if not isinstance(actor, HIOActor):
            raise TypeError(
                f"HIOPPO needs an HIOActor, got {type(actor).__name__}; use PPO for a plain MLP actor."
            )
        if actor.is_recurrent or critic.is_recurrent:
            raise ValueError("HIOPPO supports feed-forward actor and critic models only.")
        storage = HIORolloutStorage(
            storage, {HIO_TARGET_KEY: actor.frame_dim + actor.velocity_dim, HIO_CODE_KEY: actor.code_dim}
        )
        super().__init__(actor, critic, storage, optimizer=optimizer, learning_rate=learning_rate, **kwargs)
        # rsl-rl's optimiser holds every actor parameter; PPO must not train the encoder
        self.optimizer = resolve_optimizer(optimizer)(
            chain(self._raw_actor.policy_parameters(), self._raw_critic.parameters()), lr=learning_rate
        )  # type: ignore[operator]
        self.storage.on_mini_batch = self._update_encoder
        self.tf32_update = tf32_update
        self._hio_sums: dict[str, torch.Tensor | float] = defaultdict(float)
        self._hio_updates = 0
        self._last_observations: TensorDict | None = None
        """The last mini-batch's observations, for :meth:`_encoder_drift_kl`."""

    @property
    def encoder(self) -> nn.Module:
        """The HIO encoder (with its ``optimizer``)."""
        return self._raw_actor.encoder

    def process_env_step(
        self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict[str, torch.Tensor]
    ) -> None:
        """Attach this step's HIO targets and the encoder output ``act`` used, then record as rsl-rl does."""
        if CRITIC_PRE_RESET_KEY not in extras:
            raise KeyError(
                f"HIOPPO needs extras['{CRITIC_PRE_RESET_KEY}'] (N, critic_dim) from env.step(): the critic "
                "observation before resets, whose [:frame_dim] and [frame_dim:frame_dim+3] are the HIO "
                "targets."
            )
        end = self._raw_actor.frame_dim + self._raw_actor.velocity_dim
        target = extras[CRITIC_PRE_RESET_KEY][:, :end].to(self.device)
        # Shallow copy: the env's own TensorDict must not gain the key
        observations = self.transition.observations.copy()  # type: ignore[union-attr]
        observations[HIO_TARGET_KEY] = target
        observations[HIO_CODE_KEY] = self._raw_actor.last_code
        self.transition.observations = observations
        super().process_env_step(obs, rewards, dones, extras)

    def update(self) -> dict[str, float]:
        """PPO update with one encoder step per mini-batch; returns PPO's and the HIO losses."""
        self._hio_sums = defaultdict(float)
        self._hio_updates = 0
        with tf32_matmul(self.tf32_update):
            loss_dict = super().update()
        count = max(self._hio_updates, 1)
        means = {name: float(value) / count for name, value in self._hio_sums.items()}  # one host read each
        loss_dict["hio_vel_mse"] = means.get("vel_mse", 0.0)
        loss_dict["hio_swap"] = means.get("swap", 0.0)
        loss_dict["hio_vel_error_mps"] = means.get("vel_error", 0.0) / self._raw_actor.velocity_obs_scale
        loss_dict["hio_drift_kl"] = self._encoder_drift_kl()
        return loss_dict

    def _encoder_drift_kl(self) -> float:
        """How far this update's encoder steps alone move the policy: the mean KL between the action
        distributions on the last mini-batch's recorded encoder output and on the updated encoder's."""
        if self._last_observations is None:
            return 0.0
        actor, obs = self._raw_actor, self._last_observations
        with torch.no_grad():
            latents = actor.get_latent(obs), actor.get_latent(obs.exclude(HIO_CODE_KEY))
        return float(self.head_kl(*latents))

    def head_kl(self, latent: torch.Tensor, other: torch.Tensor) -> torch.Tensor:
        """The mean KL between the action distributions of the actor's MLP head on two of its inputs
        (B, frame_dim + code_dim), 0-d, without gradient."""
        actor = self._raw_actor
        params = []
        with torch.no_grad():
            for mlp_input in (latent, other):
                actor.distribution.update(actor.mlp(mlp_input))  # type: ignore[union-attr]
                params.append(tuple(p.clone() for p in actor.output_distribution_params))
            return actor.get_kl_divergence(params[0], params[1]).mean()

    def save(self) -> dict:
        """rsl-rl's dict plus the encoder optimiser state (the encoder weights are in the actor's)."""
        saved = super().save()
        saved["hio_optimizer_state_dict"] = self.encoder.optimizer.state_dict()
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        """Load as rsl-rl does; with the optimiser also restore the encoder's optimiser state."""
        load_iteration = super().load(loaded_dict, load_cfg, strict)
        if load_cfg is None or load_cfg.get("optimizer"):
            state = loaded_dict.get("hio_optimizer_state_dict")
            if state is not None:
                self.encoder.optimizer.load_state_dict(state)
            elif strict:
                raise KeyError(
                    "The checkpoint has no 'hio_optimizer_state_dict' (it was not written by HIOPPO)."
                )
            else:
                warnings.warn(
                    "Checkpoint without HIO optimiser state: the encoder's Adam starts fresh.", stacklevel=2
                )
        return load_iteration

    def _update_encoder(self, batch: RolloutStorage.Batch) -> None:
        """One encoder step on a mini-batch (called by the storage before PPO's step on it)."""
        if self._raw_actor.encoder_follows_ppo_rate:  # HIMLoco: the estimator steps at PPO's adaptive rate
            for group in self.encoder.optimizer.param_groups:
                group["lr"] = self.learning_rate
        observations: TensorDict = batch.observations  # type: ignore[assignment]
        losses = self.encoder_step(observations)
        for name, value in losses.items():
            self._hio_sums[name] += value
        self._hio_updates += 1
        self._last_observations = observations

    def encoder_step(self, observations: TensorDict) -> dict[str, torch.Tensor]:
        """One encoder step at the encoder optimiser's rate on a mini-batch's observations (with the
        :data:`HIO_TARGET_KEY` group); returns its losses as 0-d tensors (see :meth:`HIOEncoder.update`)."""
        actor = self._raw_actor
        target = observations[HIO_TARGET_KEY]
        with torch.no_grad():
            history = actor.encoder_input(observations)
        return actor.encoder.update(
            history,
            target[:, : actor.frame_dim],
            target[:, actor.frame_dim : actor.frame_dim + actor.velocity_dim],
            reduce_grads=self._reduce_encoder_gradients if self.is_multi_gpu else None,
        )

    def _reduce_encoder_gradients(self, params: Iterable[nn.Parameter]) -> None:
        """Average encoder gradients across GPUs, as rsl-rl does for the policy."""
        reduce_gradients_in_buckets(params, self.gpu_world_size, self.grad_reduce_bucket_mb)
