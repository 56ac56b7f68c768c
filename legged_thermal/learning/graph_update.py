"""HIOPPO with its update as CUDA graphs: each mini-batch's encoder step and PPO step (forward, backward, both
optimiser steps) captured once and replayed, with no host read per mini-batch.

:class:`GraphUpdateHIOPPO` is the algorithm that ``train.ppo.graph_update`` names in rsl-rl's config
(``algorithm.class_name``, :func:`~legged_thermal.learning.rsl_cfg.make_train_cfg`); rsl-rl's runner builds
and calls it as any PPO. Its update is rsl-rl-lib 5.5.1's ``PPO.update`` as HIOPPO configures it (clipped
surrogate, value loss clipped or not, entropy, rsl-rl's symmetry extension, the HIO encoder step before each
PPO step), from the functions of :mod:`legged_thermal.learning.rsl_mirror`, with what waited for the host
moved onto the device:

- rsl-rl's adaptive learning rate follows the KL on the device, in a 0-d tensor that the optimisers read:
  Adam or AdamW, fused and capturable, with a tensor ``lr`` (:mod:`legged_thermal.learning.graph_optim`);
  the encoder's tensor rate copies PPO's at each mini-batch (HIMLoco);
- the losses are summed on the device and read once per update, together with the learning rate and the
  encoder drift KL;
- the permutation is drawn on the device as rsl-rl draws it; each mini-batch's indices are copied into a
  static buffer and gathered inside the graph;
- the mirror loss sees the env's ``policy_spec()`` read once (the real env's reads three tensors to the
  host) and the actor's rows without a recorded code are re-encoded by ``torch.where``
  (:func:`policy_latent`), not by ``HIOActor.get_latent``'s ``if missing.any()``;
- the actor is not sampled in each mini-batch, so the update consumes no random numbers: the same math,
  another random stream for the next rollout.

The graphs' life cycle is :class:`~legged_thermal.learning.graph_capture.GraphCapture`'s: on CUDA the first
:data:`~legged_thermal.learning.graph_capture.WARMUP_STEPS` mini-batches of each mini-batch size run eagerly
on a side stream (real steps, not thrown away), then one graph per size is captured and replayed; they are
captured again when a tensor they read has moved (a checkpoint loaded into the optimisers) or the rollout's
shapes changed. On the CPU the same step runs eagerly: that is what the tests check (same result as the eager
update, no host read).

Why ``torch.cuda.CUDAGraph`` and not ``torch.compile(mode="reduce-overhead")``: the step mutates two
optimisers, builds TensorDicts and ``torch.distributions`` objects and calls the mirror function; under
dynamo each is a graph break or a guard, and reduce-overhead graphs only the pieces between breaks (and
falls back to eager on mutated inputs), silently, so neither the one-launch replay nor the absence of host
reads would be guaranteed. A manual capture records the whole step or fails loudly (a host read during
capture is an error), costs no compilation, and its CPU path is the captured code itself. rsl-rl-lib
5.5.1's ``compile_model`` refuses CUDA-graph modes anyway.
"""

from __future__ import annotations

from typing import Any

import torch
from rsl_rl.models import MLPModel
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from legged_thermal.learning.graph_capture import GraphCapture, Piece
from legged_thermal.learning.graph_optim import graph_ready_optimizer
from legged_thermal.learning.graph_state import ModuleBuffers
from legged_thermal.learning.models import HIO_CODE_KEY, HIOActor
from legged_thermal.learning.ppo import HIOPPO, tf32_matmul
from legged_thermal.learning.rsl_mirror import (
    OBS_PREFIX,
    Augment,
    flat_rollout,
    mini_batch_indices,
    ppo_loss_names,
    ppo_mini_batch_step,
    update_normalizers,
)

HIO_LOSS_NAMES = ("hio_vel_mse", "hio_swap", "hio_vel_error")
"""The encoder step's losses summed with PPO's (``vel_mse``, ``swap``, ``vel_error`` of
:meth:`~legged_thermal.learning.hio.HIOEncoder.update`)."""


def policy_latent(actor: HIOActor, obs: TensorDict, *, recorded: bool = True) -> torch.Tensor:
    """:meth:`HIOActor.get_latent` without its host read: rows whose recorded code is NaN (the mirrored
    samples) are re-encoded by ``torch.where``, not after ``if missing.any()``; ``recorded=False``
    re-encodes every row (``get_latent`` of the observations without the code)."""
    history = actor.encoder_input(obs)
    with torch.no_grad():  # PPO must not train the encoder
        code = torch.cat(actor.encoder(history), dim=-1)
        if recorded:
            stored = obs[HIO_CODE_KEY]
            code = torch.where(torch.isnan(stored).any(dim=-1, keepdim=True), code, stored)
    return torch.cat([history[:, : actor.frame_dim], code], dim=-1)


class _SpecOnce:
    """The env as the augmentation function sees it, with ``policy_spec()`` read once (the real env's
    reads its observation offsets, scales and default joint positions to the host at every call)."""

    def __init__(self, env: Any) -> None:
        self._env = env
        self._spec = env.policy_spec() if hasattr(env, "policy_spec") else None

    def policy_spec(self) -> dict[str, Any]:
        if self._spec is None:
            raise AttributeError(f"{type(self._env).__name__} has no policy_spec()")
        return self._spec

    def __getattr__(self, name: str) -> Any:
        return getattr(self._env, name)


class GraphUpdateHIOPPO(HIOPPO):
    """HIOPPO whose update runs as fixed-shape mini-batch steps that read nothing to the host (see the
    module doc); both optimisers are graph-ready copies (:func:`graph_ready_optimizer`). :meth:`update` is
    the whole update, :meth:`mini_batch_step` one mini-batch (the captured work). One GPU, no RND.
    """

    def __init__(self, actor: HIOActor, critic: MLPModel, storage: RolloutStorage, **kwargs: Any) -> None:
        """Build HIOPPO, check that its update can run without host reads and make the optimisers
        graph-ready.

        Args:
            actor: The actor (an :class:`HIOActor`).
            critic: The critic.
            storage: rsl-rl's storage.
            **kwargs: HIOPPO's other arguments.

        Raises:
            ValueError: Multi-GPU, RND, or an optimiser other than Adam or AdamW, naming the setting.
        """
        super().__init__(actor, critic, storage, **kwargs)
        if self.is_multi_gpu:
            raise ValueError(
                f"train.ppo.graph_update runs on one GPU, got world size {self.gpu_world_size}: rsl-rl's "
                "multi-GPU update broadcasts the adaptive learning rate through the host (lr_tensor.item() "
                "per mini-batch); set train.ppo.graph_update=false."
            )
        if self.rnd is not None:
            raise ValueError("train.ppo.graph_update does not support RND (rnd_cfg); set it to false.")
        device = torch.device(self.device)
        self.lr_on_device = torch.zeros((), device=device)
        """PPO's adaptive learning rate, read by its optimiser."""
        self.encoder_lr_on_device = torch.zeros((), device=device)
        """The encoder optimiser's rate: PPO's, copied per mini-batch, or the configured fixed one."""
        self.optimizer = graph_ready_optimizer(self.optimizer, self.lr_on_device)
        self.encoder.optimizer = graph_ready_optimizer(self.encoder.optimizer, self.encoder_lr_on_device)
        self.augment: Augment | None = None
        if self.symmetry is not None:
            env, func = _SpecOnce(self.symmetry.env), self.symmetry.data_augmentation_func
            self.augment = lambda obs=None, actions=None: func(env=env, obs=obs, actions=actions)
        self.loss_names = [*ppo_loss_names(self), *HIO_LOSS_NAMES]
        self.sums = torch.zeros(len(self.loss_names), device=device)
        """The losses of :attr:`loss_names` summed over this update's mini-batches."""
        self.sources: dict[str, torch.Tensor] = {}
        """The flattened rollout (T * N, ...) that the steps gather from (:func:`flat_rollout`): the
        storage's own tensors, or copies of those it replaces every update (the advantages) or made in
        inference mode."""
        self.indices: dict[int, torch.Tensor] = {}
        """Per mini-batch size: the static buffer of the mini-batch's sample indices."""
        self.graphs = GraphCapture(device)
        """Per mini-batch size, the graph of one mini-batch step (on the CPU every step runs eagerly)."""
        self.signature: tuple[int, ...] = ()
        """Addresses of the parameters, buffers and optimiser states when the graphs were captured."""
        self.buffers = ModuleBuffers((self._raw_actor, self._raw_critic))
        """The modules' buffers as the graphs read them (the normaliser replaces its ``_std``)."""

    def update(self) -> dict[str, float]:
        """The whole update: ``num_learning_epochs`` passes over ``num_mini_batches`` mini-batches, the
        normaliser update, the drift KL, one host read. Returns HIOPPO's loss dict (rsl-rl's keys, then
        ``hio_vel_mse``, ``hio_swap``, ``hio_vel_error_mps``, ``hio_drift_kl``)."""
        storage = self.storage
        self._bind_sources()
        if self.graphs.captured() and self._signature() != self.signature:  # e.g. a checkpoint loaded
            self.graphs.invalidate()
        self.lr_on_device.fill_(self.learning_rate)
        self.sums.zero_()
        index = None
        with tf32_matmul(self.tf32_update):
            for indices in mini_batch_indices(storage, self.num_mini_batches, self.num_learning_epochs):
                size = indices.shape[0]
                if size not in self.indices:
                    self.indices[size] = torch.zeros(size, dtype=torch.long, device=indices.device)
                index = self.indices[size]
                index.copy_(indices)
                self._run_mini_batch(index)
            update_normalizers(self._raw_actor, self._raw_critic, storage)
            self.buffers.restore()
            drift = self._drift_kl(index)
        count = self.num_learning_epochs * self.num_mini_batches
        *means, learning_rate, drift_kl = torch.cat(
            [self.sums / count, self.lr_on_device.reshape(1), drift.reshape(1)]
        ).tolist()  # the update's one host read
        self.learning_rate = learning_rate
        storage.clear()
        losses = dict(zip(self.loss_names, means, strict=True))
        losses["hio_vel_error_mps"] = losses.pop("hio_vel_error") / self._raw_actor.velocity_obs_scale
        return losses | {"hio_drift_kl": drift_kl}

    def mini_batch_step(self, index: torch.Tensor) -> None:
        """One mini-batch, the work that is captured: the encoder step, then PPO's, as the eager update
        (HIORolloutStorage's hook, then rsl-rl's step); adds its losses to :attr:`sums`.

        Args:
            index: Sample indices of the mini-batch into the flattened rollout, shape (B,).
        """
        actor = self._raw_actor
        obs, batch = self._gather(index)
        if actor.encoder_follows_ppo_rate:
            self.encoder_lr_on_device.copy_(self.lr_on_device)
        hio = self.encoder_step(obs)
        losses = ppo_mini_batch_step(
            self,
            obs,
            batch,
            actor=actor,
            critic=self._raw_critic,
            policy_forward=lambda o: actor.mlp(policy_latent(actor, o)),
            augment=self.augment,
            lr=self.lr_on_device,
        )
        self.sums.add_(torch.stack([*losses, hio["vel_mse"], hio["swap"], hio["vel_error"]]))

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        """HIOPPO's load; the learning rate read back from the optimiser is a float again."""
        load_iteration = super().load(loaded_dict, load_cfg, strict)
        self.learning_rate = float(self.learning_rate)
        return load_iteration

    def _run_mini_batch(self, index: torch.Tensor) -> None:
        """One mini-batch reading the static ``index``: eagerly on the CPU; on CUDA warm-up steps, then a
        capture per mini-batch size, then replays."""

        def step(piece: Piece) -> None:
            piece(lambda: self.mini_batch_step(index))
            if self.graphs.capturing:  # what the graph reads, to capture again when it moves
                self.signature = self._signature()
                self.buffers.pin()

        self.graphs.run(step, key=index.shape[0])

    def _gather(self, index: torch.Tensor) -> tuple[TensorDict, dict[str, torch.Tensor]]:
        """The mini-batch ``index`` of :attr:`sources`: its observations and every source by name."""
        batch = {name: tensor.index_select(0, index) for name, tensor in self.sources.items()}
        obs = {name[len(OBS_PREFIX) :]: t for name, t in batch.items() if name.startswith(OBS_PREFIX)}
        # no device: TensorDict's device check would compare "cuda" with "cuda:0" and may synchronise
        return TensorDict(obs, batch_size=[index.shape[0]]), batch

    def _bind_sources(self) -> None:
        """Point :attr:`sources` at this rollout: a storage tensor that stays put is read in place, one
        replaced since the capture (the advantages) is copied into the captured one."""
        for name, tensor in flat_rollout(self.storage).items():
            static = self.sources.get(name)
            if static is None or static.shape != tensor.shape or static.dtype != tensor.dtype:
                # an inference-mode tensor (made during the rollout) cannot be copied into later
                self.sources[name] = tensor.clone() if tensor.is_inference() else tensor
                self.graphs.invalidate()
            elif static.data_ptr() != tensor.data_ptr():
                static.copy_(tensor)

    def _signature(self) -> tuple[int, ...]:
        """Addresses of what a graph reads besides :attr:`sources`: parameters, buffers, optimiser states."""
        tensors = []
        for optimizer in (self.optimizer, self.encoder.optimizer):
            tensors += [t for state in optimizer.state.values() for t in state.values()]
            tensors += [group["lr"] for group in optimizer.param_groups]
        return self.buffers.addresses() + tuple(t.data_ptr() for t in tensors)

    def _drift_kl(self, index: torch.Tensor) -> torch.Tensor:
        """HIOPPO's ``hio_drift_kl`` on the device: the mean KL between the action distributions on the
        last mini-batch's recorded encoder output and on the updated encoder's."""
        actor, (obs, _) = self._raw_actor, self._gather(index)
        with torch.no_grad():
            latents = policy_latent(actor, obs), policy_latent(actor, obs, recorded=False)
        return self.head_kl(*latents)
