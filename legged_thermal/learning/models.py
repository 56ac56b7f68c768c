"""rsl-rl 5.5.1 actor model that contains the HIO encoder.

Use it as ``actor: {"class_name": "legged_thermal.learning.models:HIOActor", ...}``. rsl-rl builds it as
``HIOActor(obs, obs_groups, "actor", num_actions, **actor_cfg)``; everything the runner uses (sampling,
log-probabilities, entropy, KL, normalisation, state dicts, ``as_jit``/``as_onnx`` export) is inherited from
:class:`rsl_rl.models.MLPModel`, only the input of the MLP head changes:

    history (B, H*F) -> [normaliser] -> encoder -> (v_hat (B, 3), latent (B, 16)), both detached
    MLP input = [current frame (first F entries of the normalised history), v_hat, latent]   (B, F + 19)

During PPO's update the mini-batches carry the encoder output recorded when the actions were sampled
(group :data:`HIO_CODE_KEY`), and the actor reads that instead of re-running the encoder: the encoder is
trained between mini-batches, and re-encoding would move the action distribution away from the one that
sampled the actions, and the adaptive learning rate would collapse (docs/LEARNING.md, "Actor and critic").
"""

from __future__ import annotations

import copy
from collections.abc import Iterator, Sequence

import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import HiddenState
from tensordict import TensorDict
from torch import nn

from legged_thermal.learning.hio import HIOEncoder

HIO_CODE_KEY = "hio_code"
"""Observation group with the encoder output [v_hat, latent] (B, 3 + latent_dim) recorded at sampling time."""

HIO_TARGET_KEY = "hio_target"
"""Rollout-storage group with the HIO targets [next frame (F), next true velocity (3)], shape (N, F + 3)."""


class HIOActor(MLPModel):
    """Gaussian MLP policy on (current frame, encoder velocity estimate, encoder latent).

    The encoder is a submodule, so checkpoints (``state_dict``) and ``broadcast_parameters`` include it, but
    the policy reads its output without gradient and :class:`~legged_thermal.learning.ppo.HIOPPO` keeps its
    parameters out of PPO's optimiser; the encoder trains with its own optimiser (:meth:`HIOEncoder.update`).
    """

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        hidden_dims: Sequence[int] = (512, 256, 128),
        activation: str = "elu",
        obs_normalization: bool = False,
        distribution_cfg: dict | None = None,
        *,
        frame_dim: int,
        history_length: int,
        velocity_obs_scale: float,
        velocity_dim: int = 3,
        latent_dim: int = 16,
        encoder_hidden_dims: Sequence[int] = (128, 64),
        num_prototypes: int = 32,
        temperature: float = 3.0,
        sinkhorn_eps: float = 0.05,
        sinkhorn_iterations: int = 3,
        encoder_learning_rate: float | None = None,
        encoder_max_grad_norm: float = 10.0,
    ) -> None:
        """Build the encoder and the policy MLP.

        Args:
            obs: Observations from the environment (used for the group sizes).
            obs_groups: Observation sets to groups; the actor set must hold the history group (``policy``).
            obs_set: Observation set of this model (``"actor"``).
            output_dim: Number of actions (12).
            hidden_dims: Policy MLP hidden sizes.
            activation: Activation of both MLPs.
            obs_normalization: Normalise the whole history with running statistics (encoder and policy see
                it).
            distribution_cfg: rsl-rl distribution config, e.g. ``{"class_name": "...GaussianDistribution"}``.
            frame_dim: Size of one proprioceptive frame (the runner reads it from the env's observations).
            history_length: Frames in the history, newest first (the task's ``env.observations``).
            velocity_obs_scale: Factor from m/s to the velocity's observation units [1/(m/s)] (for logging
                in m/s; the task's ``env.observations.lin_vel_scale``).
            velocity_dim: Size of the velocity estimate (3).
            latent_dim: Encoder latent size (16).
            encoder_hidden_dims: Encoder and target MLP hidden sizes.
            num_prototypes: SwAV prototypes (32).
            temperature: SwAV softmax temperature (scores are divided by it).
            sinkhorn_eps: Sinkhorn-Knopp regularisation.
            sinkhorn_iterations: Sinkhorn-Knopp rounds.
            encoder_learning_rate: Encoder Adam learning rate; None: PPO's current (adaptive) rate, which
                :class:`~legged_thermal.learning.ppo.HIOPPO` sets before every encoder step (HIMLoco).
            encoder_max_grad_norm: Encoder gradient-norm clip.
        """
        # Plain ints may be set before nn.Module.__init__; MLPModel.__init__ calls _get_latent_dim() which
        # needs them
        self.frame_dim = frame_dim
        self.velocity_dim = velocity_dim
        self.latent_dim = latent_dim
        super().__init__(
            obs,
            obs_groups,
            obs_set,
            output_dim,
            list(hidden_dims),
            activation,
            obs_normalization,
            distribution_cfg,
        )
        if self.obs_dim != frame_dim * history_length:
            raise ValueError(
                f"HIOActor: the '{obs_set}' observation set {self.obs_groups} has {self.obs_dim} entries, "
                "expected "
                f"history_length * frame_dim = {history_length} * {frame_dim} = {frame_dim * history_length}."
            )
        if self.distribution is None:
            raise ValueError("HIOActor needs a distribution_cfg (PPO samples actions from it).")
        self.history_length = history_length
        self.velocity_obs_scale = velocity_obs_scale
        self.encoder_follows_ppo_rate = encoder_learning_rate is None
        """The encoder's learning rate is PPO's (set by HIOPPO per mini-batch), not a fixed one."""
        self.last_code: torch.Tensor | None = None
        """Encoder output [v_hat, latent] of the last forward pass (recorded with each transition)."""
        self.encoder = HIOEncoder(
            frame_dim,
            history_length,
            velocity_dim=velocity_dim,
            latent_dim=latent_dim,
            hidden_dims=encoder_hidden_dims,
            activation=activation,
            num_prototypes=num_prototypes,
            temperature=temperature,
            sinkhorn_eps=sinkhorn_eps,
            sinkhorn_iterations=sinkhorn_iterations,
            learning_rate=1e-3 if encoder_learning_rate is None else encoder_learning_rate,
            max_grad_norm=encoder_max_grad_norm,
        )

    def encoder_input(self, obs: TensorDict) -> torch.Tensor:
        """The (normalised) flattened history that the encoder and the policy read, shape (B, H*F)."""
        history = torch.cat([obs[group] for group in self.obs_groups], dim=-1)
        return self.obs_normalizer(history)

    def get_latent(
        self, obs: TensorDict, masks: torch.Tensor | None = None, hidden_state: HiddenState = None
    ) -> torch.Tensor:
        """MLP input [current frame, velocity estimate, latent], shape (B, frame_dim + velocity_dim +
        latent_dim); the encoder output recorded at sampling time when ``obs`` carries it (PPO's update),
        re-encoded for rows whose recorded code is NaN (the mirrored samples of
        :mod:`legged_thermal.learning.symmetry`)."""
        history = self.encoder_input(obs)
        if HIO_CODE_KEY in obs.keys():  # noqa: SIM118 (TensorDict has no plain `in`)
            code = obs[HIO_CODE_KEY]
            missing = torch.isnan(code).any(dim=-1, keepdim=True)  # rows with no recorded code (mirrored)
            if missing.any():
                with torch.no_grad():
                    code = torch.where(missing, torch.cat(self.encoder(history), dim=-1), code)
        else:
            with torch.no_grad():  # PPO must not train the encoder
                code = torch.cat(self.encoder(history), dim=-1)
        self.last_code = code
        return torch.cat([history[:, : self.frame_dim], code], dim=-1)

    def estimate_velocity(self, obs: TensorDict) -> torch.Tensor:
        """The encoder's base-velocity estimate [m/s], shape (B, 3)."""
        with torch.no_grad():
            velocity, _ = self.encoder(self.encoder_input(obs))
        return velocity / self.velocity_obs_scale

    def policy_parameters(self) -> Iterator[nn.Parameter]:
        """Parameters that PPO trains: everything except the encoder."""
        encoder_ids = {id(p) for p in self.encoder.parameters()}
        return (p for p in self.parameters() if id(p) not in encoder_ids)

    def as_jit(self) -> nn.Module:
        """Export module that contains the encoder: ``forward(obs_history (B, H*F)) -> actions (B, A)``."""
        return HIOPolicyExport(self)

    def as_onnx(self, verbose: bool) -> nn.Module:
        """Same module as :meth:`as_jit`; it carries the ONNX dummy input and tensor names too."""
        return HIOPolicyExport(self)

    @property
    def code_dim(self) -> int:
        """Size of the encoder output [v_hat, latent]."""
        return self.velocity_dim + self.latent_dim

    def _get_latent_dim(self) -> int:
        """Input size of the policy MLP head."""
        return self.frame_dim + self.code_dim


class HIOPolicyExport(nn.Module):
    """Deterministic, self-contained copy of an :class:`HIOActor` for TorchScript and ONNX (CPU)."""

    def __init__(self, model: HIOActor) -> None:
        """Copy the normaliser, the history encoder, the policy MLP and the mean extraction of ``model``."""
        super().__init__()
        self.frame_dim = model.frame_dim
        self.input_dim = model.obs_dim
        self.velocity_obs_scale = model.velocity_obs_scale
        self.obs_normalizer = copy.deepcopy(model.obs_normalizer)
        self.history_encoder = copy.deepcopy(model.encoder.history_encoder)
        self.mlp = copy.deepcopy(model.mlp)
        self.deterministic_output = model.distribution.as_deterministic_output_module()  # type: ignore[union-attr]
        self.input_names = ["obs_history"]
        self.output_names = ["actions"]

    def forward(self, obs_history: torch.Tensor) -> torch.Tensor:
        """Mean actions (B, A) of histories (B, H*F), newest frame first, raw (unnormalised) observations."""
        x = self.obs_normalizer(obs_history)
        velocity, latent = self.history_encoder(x)
        out = self.mlp(torch.cat([x[:, : self.frame_dim], velocity, latent], dim=-1))
        return self.deterministic_output(out)

    @torch.jit.export
    def estimate_velocity(self, obs_history: torch.Tensor) -> torch.Tensor:
        """The encoder's base-velocity estimate [m/s] (B, 3) of histories (B, H*F)."""
        velocity, _ = self.history_encoder(self.obs_normalizer(obs_history))
        return velocity / self.velocity_obs_scale

    @torch.jit.export
    def reset(self) -> None:
        """No recurrent state (kept for rsl-rl's export interface)."""

    @torch.jit.unused
    def get_dummy_inputs(self) -> tuple[torch.Tensor]:
        """Example input for ONNX tracing."""
        return (torch.zeros(1, self.input_dim),)
