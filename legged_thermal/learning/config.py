"""The training config schema: ``[train]`` of a task file (``TaskConfig.train``).

Every section is a frozen dataclass; a task's TOML file overrides it under ``train.ppo``, ``train.hio``,
``train.policy`` and ``train.runner``. What the environment already fixes is not configured here: the
frame size, the history length and the velocity scale come from the env's observations
(:func:`~legged_thermal.learning.rsl_cfg.observation_layout`), and the seed is the task's top-level
``seed``. :func:`~legged_thermal.learning.rsl_cfg.make_train_cfg` turns this schema into rsl-rl's dict.

This module imports neither torch nor rsl-rl, so that reading or writing a config stays light.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from legged_thermal.config import FieldValueError, check_fields


@dataclass(frozen=True)
class SymmetryConfig:
    """Mirror symmetry in PPO (rsl-rl-lib's ``symmetry_cfg``); off unless one of the two is on."""

    use_data_augmentation: bool = False
    """Append the mirrored samples to every mini-batch (policy and value losses on both)."""
    use_mirror_loss: bool = False
    """Add ``mirror_loss_coeff`` x the MSE between the actions on mirrored observations and the mirrored
    actions."""
    mirror_loss_coeff: float = 0.0
    """Weight of the mirror loss."""

    def __post_init__(self) -> None:
        check_fields(self, non_negative=("mirror_loss_coeff",))

    @property
    def enabled(self) -> bool:
        return self.use_data_augmentation or self.use_mirror_loss


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters (rsl-rl's ``algorithm`` section)."""

    learning_rate: float = 1e-3
    """Initial Adam learning rate; adapted with the KL when ``schedule`` is ``"adaptive"``."""
    num_learning_epochs: int = 5
    """Passes over each rollout."""
    num_mini_batches: int = 4
    """Mini-batches per pass (each also gets one HIO encoder step)."""
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    """Learning-rate schedule."""
    desired_kl: float = 0.01
    """Target KL divergence of the adaptive schedule."""
    clip_param: float = 0.2
    """PPO ratio clip (also the value clip)."""
    gamma: float = 0.99
    """Discount factor per policy step."""
    lam: float = 0.95
    """GAE lambda."""
    value_loss_coef: float = 1.0
    """Weight of the value loss."""
    entropy_coef: float = 0.01
    """Weight of the entropy bonus."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip of actor and critic."""
    use_clipped_value_loss: bool = True
    """Clip the value update as the policy ratio."""
    normalize_advantage_per_mini_batch: bool = False
    """Normalise advantages per mini-batch instead of per rollout."""
    optimizer: Literal["adam", "adamw", "sgd", "rmsprop"] = "adam"
    """PPO optimiser."""
    tf32_update: bool = True
    """Run the update's float32 matmuls (PPO's and the HIO encoder's, on CUDA) on TF32 tensor cores; the
    env's torch math stays float32. Only with the HIO encoder (``HIOPPO``)."""
    symmetry: SymmetryConfig = field(default_factory=SymmetryConfig)
    """Left-right mirror symmetry (rsl-rl's extension): data augmentation and/or a mirror loss."""
    graph_update: bool = False
    """Run the update as CUDA graphs (:mod:`legged_thermal.learning.graph_update`): each mini-batch's
    encoder and PPO steps captured once and replayed, the adaptive learning rate and the losses kept on
    the device (one host read per update instead of several per mini-batch); the same math as the eager
    update, and on a CPU the same code runs eagerly. Needs the HIO encoder, optimizer ``"adam"`` or
    ``"adamw"`` and one GPU. Off until measured on a GPU (docs/BENCHMARKS.md, "CUDA graphs")."""

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=(
                "learning_rate", "num_learning_epochs", "num_mini_batches", "desired_kl", "clip_param",
                "gamma", "max_grad_norm",
            ),
            non_negative=("value_loss_coef", "entropy_coef"),
            fraction=("gamma", "lam"),
        )  # fmt: skip
        if self.graph_update and self.optimizer not in ("adam", "adamw"):
            expected = f"false with optimizer '{self.optimizer}' (the graph update steps Adam or AdamW)"
            raise FieldValueError(type(self).__name__, "graph_update", True, expected)


@dataclass(frozen=True)
class HIOConfig:
    """The HIO encoder (HIMLoco) and its training; its input sizes come from the env's observations."""

    enabled: bool = True
    """Use the encoder. When False the actor is rsl-rl's plain ``MLPModel`` on the full ``policy`` history
    (H*F inputs, no velocity estimate) trained by plain PPO; the exported policy keeps the same interface."""
    encoder_hidden_dims: tuple[int, ...] = (128, 64)
    """Hidden sizes of the history encoder and of the target MLP."""
    latent_dim: int = 16
    """Size of the L2-normalised latent."""
    num_prototypes: int = 32
    """SwAV prototypes."""
    temperature: float = 3.0
    """SwAV softmax temperature; the prototype scores are divided by it (as HIMLoco does)."""
    sinkhorn_eps: float = 0.05
    """Sinkhorn-Knopp regularisation."""
    sinkhorn_iterations: int = 3
    """Sinkhorn-Knopp rounds."""
    learning_rate: float | None = None
    """Encoder Adam learning rate: None follows PPO's adaptive rate at every mini-batch, as HIMLoco does;
    a number is a fixed rate (the paper's 1e-3 moved a fine-tuned policy far through the encoder alone:
    docs/LEARNING.md, "The HIO encoder")."""
    max_grad_norm: float = 10.0
    """Encoder gradient-norm clip."""

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=(
                "latent_dim", "num_prototypes", "temperature", "sinkhorn_eps", "sinkhorn_iterations",
                "max_grad_norm",
            ),
            non_negative=("learning_rate",),
        )  # fmt: skip


@dataclass(frozen=True)
class PolicyConfig:
    """Actor and critic networks."""

    actor_hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Actor MLP hidden sizes."""
    critic_hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Critic MLP hidden sizes."""
    activation: str = "elu"
    """Activation of every MLP (rsl-rl name)."""
    init_noise_std: float = 1.0
    """Initial standard deviation of the Gaussian action noise [action units]."""
    noise_std_type: Literal["scalar", "log"] = "scalar"
    """Parameterisation of the learnt standard deviation."""
    actor_obs_normalization: bool = False
    """Running mean/std normalisation of the actor input (the history); exported with the policy."""
    critic_obs_normalization: bool = False
    """Running mean/std normalisation of the critic input."""
    mirror_averaged_export: bool = False
    """Export the mean of the actor and its mirror image, an exactly left-right symmetric policy
    (:class:`~legged_thermal.learning.symmetry.MirrorAveragedPolicy`); training is unchanged."""

    def __post_init__(self) -> None:
        check_fields(self, positive=("init_noise_std",))


@dataclass(frozen=True)
class RunnerConfig:
    """Rollouts, iterations, checkpoints and logging (the seed is the task's top-level ``seed``)."""

    num_steps_per_env: int = 24
    """Environment steps per env and iteration (rollout length)."""
    max_iterations: int = 1500
    """Total iterations of the run; a resumed run stops at the same total."""
    save_interval: int = 50
    """Write ``model_<it>.pt`` every this many iterations (and at the end)."""
    logger: str = "tensorboard"
    """rsl-rl log writer: ``"tensorboard"`` or a class path (``"WandbLogWriter"`` ...)."""
    run_name: str = ""
    """Shown by rsl-rl's logger."""
    max_minutes: float = 0.0
    """Wall-clock budget of this command [min]: after the iteration that exceeds it, save and stop (resume
    later with ``--resume``); 0 = none. Lets a long run be split across commands of a few minutes each."""
    init_at_random_ep_len: bool = True
    """Randomise the initial episode lengths (spreads resets over time)."""
    check_for_nan: bool = True
    """Raise if the env returns NaN."""
    console: Literal["concise", "rsl", "quiet"] = "concise"
    """Per-iteration console output: one line, rsl-rl's full block, or nothing."""
    console_keys: tuple[str, ...] = ("thermal/max_temperature", "Loss/hio_vel_error_mps")
    """Extra logged scalars shown on the concise line (env ``log`` keys or full tags), when present."""

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("num_steps_per_env", "save_interval"),
            non_negative=("max_iterations", "max_minutes"),
        )


@dataclass(frozen=True)
class TrainConfig:
    """Everything ``train()`` needs besides the environment."""

    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyper-parameters."""
    hio: HIOConfig = field(default_factory=HIOConfig)
    """The HIO encoder."""
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    """Actor and critic networks."""
    runner: RunnerConfig = field(default_factory=RunnerConfig)
    """Rollouts, iterations, checkpoints, logging."""

    def __post_init__(self) -> None:
        if self.ppo.graph_update and not self.hio.enabled:
            raise ValueError(
                "train.ppo.graph_update = true needs train.hio.enabled = true: the graph update is "
                "HIOPPO's, rsl-rl's plain PPO has none"
            )
