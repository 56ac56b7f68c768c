"""Hybrid Internal Optimisation (HIO): the HIMLoco-style history encoder, its losses and its optimiser.

The encoder reads the last ``history_length`` proprioceptive frames (newest first) and outputs an estimate of
the base linear velocity and a 16-d L2-normalised latent. It is trained, separately from PPO, with

- a velocity regression loss: MSE against the true (privileged) base velocity of the next step;
- a SwAV swapped-prediction loss: a target MLP encodes (next frame, true velocity) into the same latent space,
  both latents are scored against learnable prototypes, Sinkhorn-Knopp turns each set of scores into balanced
  soft codes (no gradient) and each side predicts the other side's codes.

Temperature: HIMLoco (``him_estimator.py``) divides the scores by the temperature,
``log_softmax(scores / temperature)``, and so do we: with unit-norm latents and prototypes the scores lie in
[-1, 1], so a temperature of 3.0 makes the predicted distribution soft. The swapped loss is SwAV's,
``-0.5 * (mean_b sum_k q_t log p_s + mean_b sum_k q_s log p_t)``. HIMLoco takes ``.mean()`` over batch *and*
prototypes, i.e. the same quantity divided by the number of prototypes (32); the velocity MSE is unchanged.
Learning rate: as in HIMLoco, HIOPPO sets this optimiser's rate to PPO's current (adaptive) rate before
every encoder step, unless ``train.hio.learning_rate`` gives a fixed rate (``HIOConfig.learning_rate``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

import torch
import torch.nn.functional as F
from rsl_rl.modules import MLP
from torch import nn

GradReducer = Callable[[Iterable[nn.Parameter]], None]
"""Averages the gradients of the given parameters across processes (multi-GPU), in place."""


@torch.no_grad()
def sinkhorn_knopp(scores: torch.Tensor, eps: float = 0.05, iterations: int = 3) -> torch.Tensor:
    """Balanced soft assignment of samples to prototypes (SwAV's Sinkhorn-Knopp).

    Args:
        scores: Similarities of each sample to each prototype, shape (B, K).
        eps: Entropic regularisation; smaller is closer to a hard assignment.
        iterations: Number of row/column normalisation rounds.

    Returns:
        Codes q, shape (B, K): every row sums to 1 exactly; every column sums to about B / K (equal use of
        the prototypes), the closer the more iterations.
    """
    # Subtracting the max is exact (it cancels in the normalisations) and keeps exp() finite for small eps
    q = torch.exp((scores - scores.max()) / eps).T  # (K, B)
    num_prototypes, batch_size = q.shape
    q = q / q.sum()
    for _ in range(iterations):
        q = q / q.sum(dim=1, keepdim=True) / num_prototypes  # each prototype carries 1/K of the mass
        q = q / q.sum(dim=0, keepdim=True) / batch_size  # each sample carries 1/B of the mass
    return (q * batch_size).T


def swapped_prediction_loss(
    scores_source: torch.Tensor,
    scores_target: torch.Tensor,
    codes_source: torch.Tensor,
    codes_target: torch.Tensor,
    temperature: float,
) -> torch.Tensor:
    """SwAV's swapped prediction: each view predicts the other's codes, averaged over both directions.

    Args:
        scores_source: Scores of the history latents, shape (B, K).
        scores_target: Scores of the target latents, shape (B, K).
        codes_source: Sinkhorn codes of the history latents, shape (B, K), no gradient.
        codes_target: Sinkhorn codes of the target latents, shape (B, K), no gradient.
        temperature: The scores are divided by it before the softmax.

    Returns:
        Scalar loss [nats].
    """
    log_p_source = F.log_softmax(scores_source / temperature, dim=-1)
    log_p_target = F.log_softmax(scores_target / temperature, dim=-1)
    cross_source = -(codes_target * log_p_source).sum(dim=-1).mean()
    cross_target = -(codes_source * log_p_target).sum(dim=-1).mean()
    return 0.5 * (cross_source + cross_target)


class HIOHistoryEncoder(nn.Module):
    """The deployed part of the encoder: history -> (velocity estimate, unit latent). TorchScript-able."""

    def __init__(
        self, input_dim: int, velocity_dim: int, latent_dim: int, hidden_dims: Sequence[int], activation: str
    ) -> None:
        """Build the MLP.

        Args:
            input_dim: Length of the flattened history (history_length * frame_dim).
            velocity_dim: Size of the velocity estimate (3).
            latent_dim: Size of the latent (16).
            hidden_dims: Hidden layer sizes.
            activation: Activation name as understood by rsl-rl (``"elu"``).
        """
        super().__init__()
        self.velocity_dim = velocity_dim
        self.mlp = MLP(input_dim, velocity_dim + latent_dim, list(hidden_dims), activation)

    def forward(self, obs_history: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Encode a batch of histories.

        Args:
            obs_history: Flattened histories, newest frame first, shape (B, history_length * frame_dim).

        Returns:
            Velocity estimate (B, velocity_dim) in observation units and latent (B, latent_dim) of unit norm.
        """
        out = self.mlp(obs_history)
        velocity = out[:, : self.velocity_dim]
        latent = F.normalize(out[:, self.velocity_dim :], p=2.0, dim=-1)
        return velocity, latent


class HIOEncoder(nn.Module):
    """History encoder with its training-only parts (target MLP, prototypes) and its own Adam optimiser.

    ``forward`` is what the policy uses; ``update`` runs one optimisation step of the HIO losses. The
    optimiser is
    an attribute, not a submodule, so the module's ``state_dict`` holds weights only; save
    ``optimizer.state_dict()`` separately (:class:`legged_thermal.learning.ppo.HIOPPO` does).
    """

    def __init__(
        self,
        frame_dim: int,
        history_length: int,
        *,
        velocity_dim: int = 3,
        latent_dim: int = 16,
        hidden_dims: Sequence[int] = (128, 64),
        activation: str = "elu",
        num_prototypes: int = 32,
        temperature: float = 3.0,
        sinkhorn_eps: float = 0.05,
        sinkhorn_iterations: int = 3,
        learning_rate: float = 1e-3,
        max_grad_norm: float = 10.0,
    ) -> None:
        """Build the encoder, the target MLP, the prototypes and the optimiser.

        Args:
            frame_dim: Size of one proprioceptive frame (57).
            history_length: Number of frames in the history (6).
            velocity_dim: Size of the velocity estimate (3).
            latent_dim: Size of the latent (16).
            hidden_dims: Hidden sizes of both the history MLP and the target MLP.
            activation: Activation name (``"elu"``).
            num_prototypes: Number of SwAV prototypes (32).
            temperature: Softmax temperature; the scores are divided by it (3.0).
            sinkhorn_eps: Sinkhorn-Knopp regularisation (0.05).
            sinkhorn_iterations: Sinkhorn-Knopp rounds (3).
            learning_rate: Initial Adam learning rate (1e-3); HIOPPO replaces it by PPO's rate before
                each step unless the config fixes one.
            max_grad_norm: Gradient-norm clip of each update (10).
        """
        super().__init__()
        self.frame_dim = frame_dim
        self.history_length = history_length
        self.velocity_dim = velocity_dim
        self.latent_dim = latent_dim
        self.temperature = temperature
        self.sinkhorn_eps = sinkhorn_eps
        self.sinkhorn_iterations = sinkhorn_iterations
        self.max_grad_norm = max_grad_norm
        self.history_encoder = HIOHistoryEncoder(
            frame_dim * history_length, velocity_dim, latent_dim, hidden_dims, activation
        )
        self.target = MLP(frame_dim + velocity_dim, latent_dim, list(hidden_dims), activation)
        self.prototypes = nn.Parameter(F.normalize(torch.randn(num_prototypes, latent_dim), dim=-1))
        self.optimizer = torch.optim.Adam(self.parameters(), lr=learning_rate)

    @property
    def input_dim(self) -> int:
        """Length of the flattened history that ``forward`` expects."""
        return self.frame_dim * self.history_length

    def forward(self, obs_history: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Velocity estimate (B, 3) [observation units] and unit latent (B, 16) of histories (B, 342)."""
        return self.history_encoder(obs_history)

    def losses(
        self, obs_history: torch.Tensor, next_frame: torch.Tensor, next_velocity: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Compute the HIO losses (with gradients) on one batch.

        Args:
            obs_history: Histories, newest first, shape (B, history_length * frame_dim).
            next_frame: The proprioceptive frame of the next step (pre-reset at episode ends), shape (B,
                frame_dim).
            next_velocity: True base velocity of the next step in observation units, shape (B, 3).

        Returns:
            ``vel_mse`` and ``swap`` (the two losses) and ``vel_error`` (mean L2 error of the estimate, no
            grad).
        """
        velocity, latent_source = self.history_encoder(obs_history)
        latent_target = F.normalize(
            self.target(torch.cat([next_frame, next_velocity], dim=-1)), p=2.0, dim=-1
        )
        prototypes = F.normalize(self.prototypes, p=2.0, dim=-1)
        scores_source = latent_source @ prototypes.T
        scores_target = latent_target @ prototypes.T
        codes_source = sinkhorn_knopp(scores_source.detach(), self.sinkhorn_eps, self.sinkhorn_iterations)
        codes_target = sinkhorn_knopp(scores_target.detach(), self.sinkhorn_eps, self.sinkhorn_iterations)
        swap = swapped_prediction_loss(
            scores_source, scores_target, codes_source, codes_target, self.temperature
        )
        vel_mse = F.mse_loss(velocity, next_velocity)
        vel_error = (velocity.detach() - next_velocity).norm(dim=-1).mean()
        return {"vel_mse": vel_mse, "swap": swap, "vel_error": vel_error}

    def update(
        self,
        obs_history: torch.Tensor,
        next_frame: torch.Tensor,
        next_velocity: torch.Tensor,
        *,
        reduce_grads: GradReducer | None = None,
    ) -> dict[str, torch.Tensor]:
        """Run one Adam step on ``vel_mse + swap``.

        Args:
            obs_history: Histories, newest first, shape (B, history_length * frame_dim).
            next_frame: Next proprioceptive frame, shape (B, frame_dim).
            next_velocity: True next base velocity in observation units, shape (B, 3).
            reduce_grads: Multi-GPU gradient averaging, called between backward and clipping; None on one GPU.

        Returns:
            The losses of this batch (``vel_mse``, ``swap``, ``vel_error``), before the step, as detached 0-d
            tensors on the batch's device: reading them is left to the caller (a host sync each).
        """
        with torch.no_grad():  # keep the prototypes on the unit sphere, as HIMLoco does
            self.prototypes.copy_(F.normalize(self.prototypes, p=2.0, dim=-1))
        losses = self.losses(obs_history.detach(), next_frame.detach(), next_velocity.detach())
        self.optimizer.zero_grad(set_to_none=True)
        (losses["vel_mse"] + losses["swap"]).backward()
        if reduce_grads is not None:
            reduce_grads(self.parameters())
        nn.utils.clip_grad_norm_(self.parameters(), self.max_grad_norm)
        self.optimizer.step()
        # Leave no gradients behind: PPO clips and all-reduces actor.parameters(), which include these
        self.optimizer.zero_grad(set_to_none=True)
        return {name: value.detach() for name, value in losses.items()}
