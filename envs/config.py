"""The task config schema: every section is a frozen dataclass, a task TOML file overrides it.

Importing this module imports the simulator's and the training's config dataclasses only (no Warp kernels
are built, no model is loaded, no learner code is imported).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from legged_thermal.config import check_fields
from legged_thermal.envs.randomisation import RANDOMISATION_TERMS, RandomisationParams
from legged_thermal.learning.config import TrainConfig
from legged_thermal.rewards import REWARD_TERMS, RewardParams
from legged_thermal.sim import SimConfig
from legged_thermal.thermal.cbf import CBFConfig

if TYPE_CHECKING:
    from legged_thermal.thermal.params import ThermalParams

COMMAND_RANGE_NAMES = ("lin_vel_x", "lin_vel_y", "ang_vel_yaw")
"""The command's ranges of :class:`CommandConfig`, in the command's order (v_x, v_y [m/s], yaw rate
[rad/s])."""


@dataclass(frozen=True)
class CommandConfig:
    """Omnidirectional velocity commands, resampled during the episode."""

    lin_vel_x: tuple[float, float] = (-1.0, 1.2)
    """Forward velocity range [m/s]."""
    lin_vel_y: tuple[float, float] = (-0.6, 0.6)
    """Lateral velocity range [m/s]."""
    ang_vel_yaw: tuple[float, float] = (-1.0, 1.0)
    """Yaw rate range [rad/s]."""
    resample_time_s: float = 10.0
    """Time between resamplings [s]; 0 keeps the command of the reset for the whole episode."""
    standing_fraction: float = 0.05
    """Fraction of sampled commands set to zero (standing still) [-]."""
    small_command_threshold: float = 0.1
    """Planar commands with a norm below this are set to zero [m/s]."""
    turning_fraction: float = 0.0
    """Fraction of sampled commands that turn in place: the planar command set to zero, the yaw rate
    kept [-]."""

    def __post_init__(self) -> None:
        check_fields(
            self,
            non_negative=("resample_time_s", "small_command_threshold"),
            fraction=("standing_fraction", "turning_fraction"),
            ordered=COMMAND_RANGE_NAMES,
        )

    @property
    def ranges(self) -> dict[str, list[float]]:
        """The ranges by name, ``[low, high]`` [m/s, m/s, rad/s]: policy.json's ``command_ranges``."""
        return {name: [float(v) for v in getattr(self, name)] for name in COMMAND_RANGE_NAMES}


@dataclass(frozen=True)
class ObservationConfig:
    """Scales and noise of the proprioceptive frame o_t (paper eq. 5); obs = (x - offset) * scale."""

    history_length: int = 6
    """Frames in the ``policy`` group, newest first."""
    lin_vel_scale: float = 2.0
    """Base linear velocity (commands v_x, v_y and the privileged velocity) [1/(m/s)]."""
    ang_vel_scale: float = 0.25
    """Base angular velocity and the yaw-rate command [1/(rad/s)]."""
    joint_pos_scale: float = 1.0
    """Joint positions relative to the default pose [1/rad]."""
    joint_vel_scale: float = 0.05
    """Joint velocities [1/(rad/s)]."""
    temperature_offset: float = 60.0
    """Temperatures are observed relative to this value [C]: a normalisation constant that the shipped
    policies were trained with, not T_max (``thermal.barrier.t_max`` does not move it)."""
    temperature_scale: float = 0.1
    """Temperature scale [1/K]."""
    external_force_scale: float = 0.02
    """Privileged external force (critic only) [1/N]."""
    noise: bool = True
    """Add uniform sensor noise (the amplitudes below, in physical units)."""
    ang_vel_noise: float = 0.2
    """[rad/s]"""
    gravity_noise: float = 0.05
    """[-]"""
    joint_pos_noise: float = 0.01
    """[rad]"""
    joint_vel_noise: float = 1.5
    """[rad/s]"""
    temperature_quantum: float = 1.0
    """The robot reports motor temperatures in whole degrees: observed T is rounded to this [K]; 0 = off."""
    temperature_lag_s: float = 1.0
    """Time constant of the first-order lag of the reported temperature [s]; 0 = no lag."""

    def __post_init__(self) -> None:
        noise = ("ang_vel_noise", "gravity_noise", "joint_pos_noise", "joint_vel_noise")
        check_fields(
            self,
            positive=("history_length",),
            non_negative=(*noise, "temperature_quantum", "temperature_lag_s"),
        )


@dataclass(frozen=True)
class TerminationConfig:
    """Episode ends other than the time-out."""

    contact_bodies: bool = True
    """End on trunk or thigh contact with the ground."""
    min_base_height: float = 0.15
    """End when the base is lower than this above the ground [m]."""
    max_tilt_cos: float = 0.5
    """End when the base's up axis is tipped so far that -g_z (cos of the tilt) falls below this [-]."""


@dataclass(frozen=True)
class ThermalEnvConfig:
    """The thermal network inside the environment."""

    params_file: str = ""
    """Thermal parameter file; empty = the packaged ``resources/robots/a1/thermal.toml``."""
    joule_coeff: float = 0.0
    """Override of the Joule coefficient k [W/Nm^2]; 0 keeps the file's (calibrated) value."""
    barrier: CBFConfig = field(default_factory=CBFConfig)
    """T_max (the protection temperature: logged, flagged in the telemetry, ``t_max_C`` of ``policy.json``
    for the evaluations), the CBF reward's clip band and the eq. 8 reference condition from which the
    env's thermal network derives gamma_T."""
    initial_temperature: float = 35.0
    """Motor (and PC) temperature at reset when ``initial_motor_temperature`` is disabled [C]."""
    ambient: float = 25.0
    """Ambient temperature when ``ambient_temperature`` is disabled [C]."""

    def __post_init__(self) -> None:
        check_fields(self, non_negative=("joule_coeff",))

    def load_params(self) -> ThermalParams:
        """The network's parameters: the file's (``params_file``), with ``joule_coeff`` when set."""
        from legged_thermal.thermal.params import load_thermal_params

        params = load_thermal_params(self.params_file or None)
        return params.replace(joule_coeff=self.joule_coeff) if self.joule_coeff > 0.0 else params


@dataclass(frozen=True)
class EnvConfig:
    """The environment as a whole."""

    num_envs: int = 4096
    """Parallel envs (``--num-envs``)."""
    episode_length_s: float = 20.0
    """Episode length [s]."""
    action_scale: float = 0.25
    """Joint target = default pose + action_scale * action [rad]."""
    action_clip: float = 100.0
    """Actions are clipped to +-this before scaling [-]."""
    only_positive_rewards: bool = False
    """Clip each step's total reward at zero before the termination penalty is added (legged_gym's
    ``only_positive_rewards``), so that ending an episode early never pays."""
    randomisation_ramp_steps: int = 0
    """Randomisation curriculum: the ranges grow linearly from each term's nominal value to the full range
    over this many control steps of every env (iterations x steps per env); 0 = full ranges at once."""
    graph_step: bool = False
    """Step the env of the training rollout as CUDA graphs (:mod:`legged_thermal.learning.graph_rollout`):
    each step's torch work (action bookkeeping; thermal network, rewards, terminations, masked resets,
    observations) captured once as two graphs around the simulator's own and replayed, nothing read to the
    host per step, while rsl-rl's loop runs the policy and the storage writes around it. The same results
    as the eager rollout; on a CPU the same code runs eagerly. Steps in which an interval randomisation
    term is due run eagerly. Needs ``train.hio.enabled`` (the combination the tests cover). Off until
    measured on a GPU (docs/BENCHMARKS.md, "CUDA graphs")."""
    commands: CommandConfig = field(default_factory=CommandConfig)
    observations: ObservationConfig = field(default_factory=ObservationConfig)
    terminations: TerminationConfig = field(default_factory=TerminationConfig)
    thermal: ThermalEnvConfig = field(default_factory=ThermalEnvConfig)

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("num_envs", "episode_length_s", "action_scale", "action_clip"),
            non_negative=("randomisation_ramp_steps",),
        )


def _default_rewards() -> dict[str, RewardParams]:
    """Every registered reward term at its defaults (weight 0 = off); the task files set the weights."""
    return {name: REWARD_TERMS.get(name).Params() for name in REWARD_TERMS.names()}


def _default_randomisation() -> dict[str, RandomisationParams]:
    """Every registered randomisation term at its defaults: the paper's table 1 enabled, the actuator and
    joint terms beyond it (joint friction, damping, armature, PD gains) off until a task enables them."""
    return {name: RANDOMISATION_TERMS.get(name).Params() for name in RANDOMISATION_TERMS.names()}


@dataclass(frozen=True)
class TaskConfig:
    """Everything a training run needs; saved as ``config.toml`` in the run folder."""

    task: str = "a1_thermal"
    """Registered task name."""
    seed: int = 1
    """Seed of the simulator, randomisation, policy initialisation and PPO."""
    env: EnvConfig = field(default_factory=EnvConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    rewards: dict[str, RewardParams] = field(
        default_factory=_default_rewards, metadata={"registry": REWARD_TERMS}
    )
    """Reward terms by key: ``[rewards.<key>] weight = ...`` plus the term's parameters."""
    randomisation: dict[str, RandomisationParams] = field(
        default_factory=_default_randomisation, metadata={"registry": RANDOMISATION_TERMS}
    )
    """Randomisation terms by key: ``[randomisation.<key>] mode, range, enabled``."""
    train: TrainConfig = field(default_factory=TrainConfig)

    def __post_init__(self) -> None:
        if self.env.graph_step and not self.train.hio.enabled:
            raise ValueError(
                "env.graph_step = true needs train.hio.enabled = true: the graph rollout is tested with the "
                "HIO learner only"
            )
