"""rsl-rl 5.5.1's ``train_cfg`` dict, made from the training config and the environment's observation sizes.

:func:`observation_layout` reads the sizes the HIO encoder is built for from the env (they are the task's
``env.observations``, not training settings); :func:`make_train_cfg` combines them with a
:class:`~legged_thermal.learning.config.TrainConfig`. Like the config, this module imports neither torch
nor rsl-rl.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from legged_thermal.learning.config import SymmetryConfig, TrainConfig

HIO_ACTOR_CLASS = "legged_thermal.learning.models:HIOActor"
HIO_PPO_CLASS = "legged_thermal.learning.ppo:HIOPPO"
GRAPH_UPDATE_PPO_CLASS = "legged_thermal.learning.graph_update:GraphUpdateHIOPPO"
PPO_CLASS = "rsl_rl.algorithms:PPO"
MIRROR_FUNCTION = "legged_thermal.learning.symmetry:mirror_a1"


@dataclass(frozen=True)
class ObservationLayout:
    """The environment's observation sizes that the HIO encoder is built for (:func:`observation_layout`)."""

    frame_dim: int
    """Size of one proprioceptive frame o_t (57 for the A1 task)."""
    history_length: int
    """Frames in the ``policy`` observation, newest first (``env.observations.history_length``)."""
    velocity_obs_scale: float
    """Observation scale of the base velocity, obs = scale * v [1/(m/s)] (``env.observations.lin_vel_scale``);
    only converts the logged velocity error to m/s."""


def observation_layout(env: Any, *, hio: bool = True) -> ObservationLayout:
    """The encoder's input sizes, from the env's observation groups and its ``cfg.env.observations``.

    Args:
        env: An ``rsl_rl.env.VecEnv`` whose ``cfg`` is the task's ``TaskConfig``.
        hio: Check the ``critic`` group for the HIO targets too.

    Raises:
        ValueError: A missing ``policy`` or ``critic`` group, a ``policy`` group that is not a whole number
            of frames, or (``hio``) a ``critic`` group too short for the frame and the base velocity.
    """
    obs = env.get_observations()
    missing = [group for group in ("policy", "critic") if group not in obs]
    if missing:
        raise ValueError(
            f"The environment's observations lack the groups {missing}; it has {list(obs.keys())}."
        )
    obs_cfg = env.cfg.env.observations
    history_length, policy_dim = obs_cfg.history_length, obs["policy"].shape[-1]
    if policy_dim % history_length:
        raise ValueError(
            f"obs['policy'] has {policy_dim} entries, not a whole number of frames for "
            f"env.observations.history_length = {history_length}."
        )
    frame_dim = policy_dim // history_length
    if hio and obs["critic"].shape[-1] < frame_dim + 3:
        raise ValueError(
            f"obs['critic'] has {obs['critic'].shape[-1]} entries; HIO needs at least frame_dim + 3 = "
            f"{frame_dim + 3} (frame, then the true base velocity)."
        )
    return ObservationLayout(frame_dim, history_length, obs_cfg.lin_vel_scale)


def symmetry_cfg(cfg: SymmetryConfig) -> dict[str, Any] | None:
    """rsl-rl's ``algorithm.symmetry_cfg`` for ``cfg`` (None when off)."""
    if not cfg.enabled:
        return None
    return {
        "data_augmentation_func": MIRROR_FUNCTION,
        "use_data_augmentation": cfg.use_data_augmentation,
        "use_mirror_loss": cfg.use_mirror_loss,
        "mirror_loss_coeff": cfg.mirror_loss_coeff,
    }


def algorithm_class(cfg: TrainConfig) -> str:
    """rsl-rl's ``algorithm.class_name`` for ``cfg``: HIOPPO with the HIO encoder, its graph-update subclass
    with ``ppo.graph_update``, rsl-rl's PPO without the encoder."""
    if not cfg.hio.enabled:
        return PPO_CLASS
    return GRAPH_UPDATE_PPO_CLASS if cfg.ppo.graph_update else HIO_PPO_CLASS


def make_train_cfg(cfg: TrainConfig, layout: ObservationLayout) -> dict[str, Any]:
    """rsl-rl 5.5.1's ``train_cfg`` dict for ``cfg`` and the env's ``layout``: a fresh dict on every call (the
    runner mutates it)."""
    policy, hio = cfg.policy, cfg.hio
    actor: dict[str, Any] = {
        "class_name": "rsl_rl.models:MLPModel",
        "hidden_dims": list(policy.actor_hidden_dims),
        "activation": policy.activation,
        "obs_normalization": policy.actor_obs_normalization,
        "distribution_cfg": {
            "class_name": "rsl_rl.modules:GaussianDistribution",
            "init_std": policy.init_noise_std,
            "std_type": policy.noise_std_type,
        },
    }
    if hio.enabled:
        actor |= {
            "class_name": HIO_ACTOR_CLASS,
            "frame_dim": layout.frame_dim,
            "history_length": layout.history_length,
            "latent_dim": hio.latent_dim,
            "encoder_hidden_dims": list(hio.encoder_hidden_dims),
            "num_prototypes": hio.num_prototypes,
            "temperature": hio.temperature,
            "sinkhorn_eps": hio.sinkhorn_eps,
            "sinkhorn_iterations": hio.sinkhorn_iterations,
            "encoder_learning_rate": hio.learning_rate,
            "encoder_max_grad_norm": hio.max_grad_norm,
            "velocity_obs_scale": layout.velocity_obs_scale,
        }
    # graph_update chooses the class (TrainConfig allows it only with HIO); tf32_update is HIOPPO's
    not_ppo_kwargs = (
        {"symmetry", "graph_update"} if hio.enabled else {"symmetry", "graph_update", "tf32_update"}
    )
    return {
        "run_name": cfg.runner.run_name,
        "num_steps_per_env": cfg.runner.num_steps_per_env,
        "save_interval": cfg.runner.save_interval,
        "check_for_nan": cfg.runner.check_for_nan,
        "logger": cfg.runner.logger,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "algorithm": {
            "class_name": algorithm_class(cfg),
            **{k: v for k, v in dataclasses.asdict(cfg.ppo).items() if k not in not_ppo_kwargs},
            "symmetry_cfg": symmetry_cfg(cfg.ppo.symmetry),
        },
        "actor": actor,
        "critic": {
            "class_name": "rsl_rl.models:MLPModel",
            "hidden_dims": list(policy.critic_hidden_dims),
            "activation": policy.activation,
            "obs_normalization": policy.critic_obs_normalization,
        },
    }
