"""A run-time thermal governor: the operator's velocity command scaled so that no motor reaches T_max.

Between the operator and any policy. Each control step it takes the measured motor temperatures and
the step's RMS torques and joint speeds (:meth:`ThermalGovernor.update`), and returns the factor on the
command (1: the command as given, 0: stand or lie down). It works per robot on batched tensors
(N robots, on any device) and knows nothing of the simulator: a robot's controller calls it with N = 1.

Model. The online estimator (:mod:`.online`) fits each motor's Joule scale and the ambient temperature
to the temperature history, and gives the network's state (the unmeasured PC included). From that state,
with the recent heat held (each motor's filtered tau_rms^2 times its estimated Joule coefficient, plus
driver and friction heat), the network predicts every motor's temperature at the points of a horizon
(``horizon_s``), exactly, with the ZOH matrices of each point (:func:`~.network.discretize_zoh`).

Barrier. With the limit T_lim = T_max - ``margin_C`` and h_i = T_lim - T_i, the barrier of the paper's
eq. 7 (dh/dt >= -gamma_T h) integrated over a prediction time tau is h_i(t + tau) >= exp(-gamma_T tau)
h_i(t). The governor asks it of the predicted temperatures at every horizon point; its violation

    v = max over motors i and points tau of  T_i(t + tau) - T_lim + exp(-gamma_T tau) (T_lim - T_i(t))  [K]

drives the command scale s: down at ``slow_down_gain`` v per second while v > 0 (at most ``max_rate``),
held while -``hysteresis_C`` <= v <= 0, up at ``speed_up_rate`` below that. gamma_T is the barrier rate
of eq. 8 with the network (``docs/THERMAL.md``); where the temperature is far below T_lim only a very
fast rise binds, near it the prediction must stay under T_lim.

Fallbacks, in order (``mode``): walking with s in [``min_scale``, 1]; standing (s = 0) once s has sat at
``min_scale`` with v > 0 for ``fallback_delay_s``; lying down once standing has been unsafe as long (at
once from the slowest walk with ``stand`` off), or at once when a motor comes within ``emergency_margin_C``
of T_max. From standing or lying down it walks
again, at ``min_scale``, once the hottest motor has cooled ``resume_margin_C`` under T_lim and under its
temperature when walking stopped: minutes later, so the modes do not chatter. How a robot lies down and
stands up again (:class:`RestConfig`) is the controller's and the evaluation's part, not the governor's.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from pathlib import Path

import torch

from legged_thermal.config import check_fields
from legged_thermal.sim.robot import LEG_LYING_POSE

from .cbf import SECONDS_PER_MINUTE, CBFConfig
from .heat import constant_heat, motor_heat
from .network import barrier_gamma_T, discretize_zoh, state_space_matrices
from .online import EstimatorConfig, OnlineThermalEstimator
from .params import ThermalParams

WALK, STAND, LIE = 0, 1, 2
"""The governor's modes (``GovernorState.mode``)."""
MODE_NAMES = ("walk", "stand", "lie")


@dataclass(frozen=True)
class RestConfig:
    """How a robot lies down when the governor says so and stands up when it lets it walk again
    (``[rest]``; :mod:`legged_thermal.eval.resting`, :mod:`legged_thermal.deploy.controller`)."""

    lie_s: float = 1.5
    """Time to move the joints from where they are to ``lying_pose`` [s]; then damping, no torque."""
    stand_s: float = 1.5
    """Time to move them from where they lie to the policy's default pose [s]."""
    hold_s: float = 0.5
    """Time the default pose is held before the policy walks again [s]."""
    lying_pose: tuple[float, float, float] = LEG_LYING_POSE
    """Hip, thigh and calf angle of each leg lying on the belly [rad] (the A1's,
    :data:`legged_thermal.sim.robot.LEG_LYING_POSE`)."""

    def __post_init__(self) -> None:
        check_fields(self, positive=("lie_s", "stand_s"), non_negative=("hold_s",))
        if len(self.lying_pose) != 3:
            raise ValueError(f"lying_pose must be (hip, thigh, calf) [rad], got {self.lying_pose!r}")


@dataclass(frozen=True)
class GovernorConfig:
    """The governor's parameters (``resources/robots/a1/governor.toml`` gives the shipped values)."""

    margin_C: float = 1.0
    """T_lim = T_max - margin [K]: room for the prediction's error and the reading's quantum."""
    period_s: float = 0.1
    """Period of the governor's decisions and of the estimator's steps [s]; the control steps between
    add to the mean squared torques and joint speeds of the period."""
    horizon_s: float = 120.0
    """Longest prediction time [s]; the barrier is checked at ``horizon_points`` points up to it."""
    horizon_points: int = 8
    """Prediction points, evenly spaced over the horizon."""
    gamma_T: float | None = None
    """Barrier rate [1/min]; None: the task's, eq. 8 with the network (``ThermalNetwork.gamma_T``)."""
    hysteresis_C: float = 0.5
    """Band of the barrier violation below 0 in which the scale is held [K]."""
    slow_down_gain: float = 0.02
    """Rate of slowing down per kelvin of violation [1/(K s)]."""
    max_rate: float = 0.05
    """Fastest change of the scale [1/s]."""
    speed_up_rate: float = 0.005
    """Rate of speeding up again when the prediction is clear of the limit [1/s]."""
    min_scale: float = 0.3
    """Slowest walking: below this factor the policy would barely walk [-]."""
    heat_filter_s: float = 5.0
    """Time constant of the filter on tau_rms^2 and joint speed whose values are held in the prediction
    [s]: longer than a stride, shorter than the motors' time constants."""
    fallback_delay_s: float = 10.0
    """How long a mode must be unsafe before the next fallback [s]: longer than ``heat_filter_s``, so that
    the prediction has seen the slower gait's heat."""
    stand: bool = False
    """Whether the first fallback is standing (the policy at a zero command); off, the slowest walk falls
    back to lying down. Off for the A1: the shipped policies stand no cooler than they walk slowly, and one
    stands badly enough with 3 kg to fall (``docs/RESULTS.md``, the governor)."""
    resume_margin_C: float = 3.0
    """Standing or lying down ends when the hottest motor is this far under T_lim and under its
    temperature when walking stopped [K]."""
    emergency_margin_C: float = 0.3
    """A motor this close to T_max lies the robot down at once [K]."""
    reading_quantum_C: float = 1.0
    """Resolution of the temperature readings [K] (the A1 reports whole degrees): the prediction starts
    from the model's state with each motor moved into its reading's quantum."""
    time_to_limit_step_s: float = 30.0
    """Resolution of the predicted time to T_max [s] (logged)."""
    time_to_limit_max_min: float = 60.0
    """Longest predicted time to T_max [min]; longer is reported as infinite."""
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    """The online fit of the Joule scales and the ambient."""
    rest: RestConfig = field(default_factory=RestConfig)
    """Lying down and standing up again."""

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=(
                "margin_C",
                "period_s",
                "horizon_s",
                "horizon_points",
                "gamma_T",
                "slow_down_gain",
                "max_rate",
                "heat_filter_s",
                "time_to_limit_step_s",
                "time_to_limit_max_min",
            ),
            non_negative=(
                "hysteresis_C",
                "speed_up_rate",
                "fallback_delay_s",
                "resume_margin_C",
                "reading_quantum_C",
            ),
            fraction=("min_scale",),
        )
        check_fields(self, non_negative=("emergency_margin_C",))
        if self.emergency_margin_C >= self.margin_C:
            raise ValueError(
                f"emergency_margin_C ({self.emergency_margin_C}) must be smaller than margin_C "
                f"({self.margin_C}): the emergency lies between T_lim and T_max"
            )


@dataclass(frozen=True)
class GovernorState:
    """What the governor decided at its last update, per robot (for the log)."""

    scale: torch.Tensor
    """Factor on the operator's command (N,) [-]; 0 while standing or lying down."""
    mode: torch.Tensor
    """:data:`WALK`, :data:`STAND` or :data:`LIE` (N,) long."""
    violation_C: torch.Tensor
    """Barrier violation v (N,) [K]; > 0: slowing down."""
    predicted_peak_C: torch.Tensor
    """Hottest predicted motor over the horizon (N,) [C]."""
    joule_scale: torch.Tensor
    """Estimated Joule scale per motor (N, M) [-]."""
    joule_scale_pooled: torch.Tensor
    """One estimated Joule scale for all motors (N,) [-]."""
    ambient_C: torch.Tensor
    """Estimated ambient temperature (N,) [C]."""


def _prediction_matrices(params: ThermalParams, times_s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(A(t), B(t)) of the network for each time (P,) [s]: (P, n, n) and (P, n, n + 1), float64."""
    F, G = state_space_matrices(params)
    t = times_s.to(torch.float64).view(-1, 1, 1)
    return discretize_zoh(F * t, G * t, 1.0)


class ThermalGovernor:
    """Scales each robot's command so that its motors stay under T_max (see the module docstring).

    Args:
        params: The thermal network (the file's parameters; the estimator scales its Joule coefficient).
        num_envs: Robots N.
        dt: Period of :meth:`update` [s] (the control step); the governor decides every ``period_s``
            of the config, rounded to whole control steps.
        t_max: Protection temperature T_max [C].
        gamma_T: The task's barrier rate [1/min] (``ThermalNetwork.gamma_T``), unless the config sets one.
        config: The governor's parameters.
        device: Where the buffers live.
    """

    def __init__(
        self,
        params: ThermalParams,
        num_envs: int,
        *,
        dt: float,
        t_max: float,
        gamma_T: float,
        config: GovernorConfig = GovernorConfig(),
        device: str | torch.device = "cpu",
    ) -> None:
        self.params, self.config, self.dt, self.t_max = params, config, float(dt), float(t_max)
        self.num_envs, self.device = num_envs, torch.device(device)
        self.gamma_T = config.gamma_T if config.gamma_T is not None else float(gamma_T)
        self.t_limit = self.t_max - config.margin_C
        self._period_steps = max(1, round(config.period_s / self.dt))
        self.period = self._period_steps * self.dt
        """Period of the decisions [s]."""
        self.estimator = OnlineThermalEstimator(
            params, num_envs, dt=self.period, config=config.estimator, device=self.device
        )
        f64 = {"dtype": torch.float64, "device": self.device}
        m, n = params.num_motors, params.num_states
        self._m, self._n = m, n
        horizon = torch.linspace(0.0, config.horizon_s, config.horizon_points + 1, **f64)[1:]
        self._horizon_A, self._horizon_B = (t.to(**f64) for t in _prediction_matrices(params, horizon))
        decay = torch.exp(-self.gamma_T * horizon / SECONDS_PER_MINUTE)
        self._barrier_decay = decay.view(1, -1, 1)  # exp(-gamma_T tau) per point
        steps = max(1, math.floor(config.time_to_limit_max_min * 60.0 / config.time_to_limit_step_s))
        self._limit_times = torch.arange(1, steps + 1, **f64) * config.time_to_limit_step_s
        self._limit_A, self._limit_B = (t.to(**f64) for t in _prediction_matrices(params, self._limit_times))
        self._constant_heat = constant_heat(params).to(**f64)
        self._filter = 1.0 - math.exp(-self.period / config.heat_filter_s)
        self._tau_sq = torch.zeros(num_envs, m, **f64)
        self._speed = torch.zeros(num_envs, m, **f64)
        self._tau_sq_sum = torch.zeros(num_envs, m, **f64)
        self._speed_sum = torch.zeros(num_envs, m, **f64)
        self._count = 0
        self._scale = torch.ones(num_envs, **f64)
        self._mode = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self._unsafe_s = torch.zeros(num_envs, **f64)
        self._stopped_C = torch.full((num_envs,), self.t_limit, **f64)
        """Hottest motor when walking last stopped, at most T_lim (N,) [C]: resuming needs it cooled."""
        self._start = torch.zeros(num_envs, n, **f64)
        """Where the last decision's prediction started (N, n) [C]."""
        self.state = GovernorState(
            scale=self._scale.clone(),
            mode=self._mode.clone(),
            violation_C=torch.zeros(num_envs, **f64),
            predicted_peak_C=torch.zeros(num_envs, **f64),
            joule_scale=self.estimator.joule_scale,
            joule_scale_pooled=self.estimator.joule_scale_pooled,
            ambient_C=self.estimator.ambient,
        )

    @classmethod
    def for_barrier(
        cls,
        params: ThermalParams,
        barrier: CBFConfig,
        num_envs: int,
        *,
        dt: float,
        t_max: float,
        config: GovernorConfig = GovernorConfig(),
        device: str | torch.device = "cpu",
    ) -> ThermalGovernor:
        """The governor of the network ``params`` whose gamma_T is eq. 8's with ``barrier`` (a task's
        ``env.thermal.barrier``) at the control step ``dt`` [s], as the task's env derives it
        (:func:`~.network.barrier_gamma_T`); the other arguments as the constructor's."""
        gamma_T = barrier_gamma_T(params, barrier, dt=dt)
        return cls(params, num_envs, dt=dt, t_max=t_max, gamma_T=gamma_T, config=config, device=device)

    def reset(self, env_mask: torch.Tensor, motor_temperature: torch.Tensor) -> None:
        """Start the robots in ``env_mask`` (N,) bool afresh (walking at full command, a new fit) from
        their readings (N, M) [C]."""
        mask = env_mask.to(self.device)
        self.estimator.reset(mask, motor_temperature)
        for buffer in (self._tau_sq, self._speed, self._tau_sq_sum, self._speed_sum):
            buffer.masked_fill_(mask.unsqueeze(1), 0.0)
        self._scale.masked_fill_(mask, 1.0)
        self._mode.masked_fill_(mask, WALK)
        self._unsafe_s.masked_fill_(mask, 0.0)
        self._stopped_C.masked_fill_(mask, self.t_limit)

    def _heat(self) -> torch.Tensor:
        """The heat the prediction holds per node (N, n) [W]: each motor's filtered tau_rms^2 times its
        estimated Joule coefficient, its friction heat and the constant heat."""
        joule_coeff = self.params.joule_coeff * self.estimator.joule_scale
        motor = motor_heat(
            self._tau_sq, self._speed, joule_coeff=joule_coeff, friction_torque=self.params.friction_torque
        )
        heat = self._constant_heat.repeat(self.num_envs, 1)
        heat[:, : self._m] += motor
        return heat

    def _predict(self, A: torch.Tensor, B: torch.Tensor, start: torch.Tensor) -> torch.Tensor:
        """Motor temperatures (N, P, M) [C] at the P times of ``(A, B)`` (P, n, n), (P, n, n + 1) from the
        node temperatures ``start`` (N, n) [C], with :meth:`_heat` and the estimated ambient held."""
        inputs = torch.cat([self._heat(), self.estimator.ambient.unsqueeze(1)], dim=1)
        x = torch.einsum("pij,nj->npi", A, start) + torch.einsum("pij,nj->npi", B, inputs)
        return x[..., : self._m]

    def start_state(self, motor_temperature: torch.Tensor) -> torch.Tensor:
        """Where the prediction starts (N, n) [C]: the estimator's node temperatures, each motor's moved
        into its reading's quantum (the model's smooth value where it agrees with the reading (N, M)
        [C], the nearest value the reading allows where not)."""
        state = self.estimator.state.clone()
        half = self.config.reading_quantum_C / 2.0
        reading = motor_temperature.to(state)
        state[:, : self._m] = torch.clamp(state[:, : self._m], reading - half, reading + half)
        return state

    def minutes_to_t_max(self) -> torch.Tensor:
        """Predicted time until a motor reaches T_max with the heat of the last decision held (N,) [min],
        to ``time_to_limit_step_s``; 0 at or over T_max, inf: not within ``time_to_limit_max_min``. For the
        log: computed when asked, not by :meth:`update`."""
        future = self._predict(self._limit_A, self._limit_B, self._start).amax(dim=2)  # (N, P)
        reached = future >= self.t_max
        first = torch.where(reached.any(dim=1), reached.float().argmax(dim=1), -1)
        minutes = torch.where(
            first >= 0, self._limit_times[first.clamp(min=0)] / SECONDS_PER_MINUTE, math.inf
        )
        return torch.where(self._start[:, : self._m].amax(dim=1) >= self.t_max, 0.0, minutes)

    def update(
        self, motor_temperature: torch.Tensor, tau_rms: torch.Tensor, joint_speed: torch.Tensor
    ) -> torch.Tensor:
        """One control step: the readings at its end (N, M) [C], its RMS torques (N, M) [N m] and joint
        speeds (N, M) [rad/s]. Returns the factor on each robot's command (N,) [-] for the next steps:
        a new one every ``period``, the last one between."""
        self._tau_sq_sum += tau_rms.to(self._tau_sq_sum).square()
        self._speed_sum += joint_speed.to(self._speed_sum).abs()
        self._count += 1
        if self._count >= self._period_steps:
            tau_sq, speed = self._tau_sq_sum / self._count, self._speed_sum / self._count
            self._tau_sq_sum.zero_()
            self._speed_sum.zero_()
            self._count = 0
            self._decide(motor_temperature, tau_sq, speed)
        return self.state.scale

    def _decide(self, motor_temperature: torch.Tensor, tau_sq: torch.Tensor, speed: torch.Tensor) -> None:
        """A period's decision from the readings (N, M) [C] at its end and its mean squared torques
        (N, M) [(N m)^2] and joint speeds (N, M) [rad/s]: the estimator's step, the prediction, the scale,
        the mode and :attr:`state`."""
        cfg, dt = self.config, self.period
        self.estimator.update(motor_temperature, tau_sq.sqrt(), speed)
        self._tau_sq += self._filter * (tau_sq - self._tau_sq)
        self._speed += self._filter * (speed - self._speed)
        start = self._start = self.start_state(motor_temperature)
        now = start[:, None, : self._m]
        ahead = self._predict(self._horizon_A, self._horizon_B, start)
        violation = (ahead - self.t_limit + self._barrier_decay * (self.t_limit - now)).amax(dim=(1, 2))
        hottest = start[:, : self._m].amax(dim=1)

        walking, standing = self._mode == WALK, self._mode == STAND
        step = torch.where(
            violation > 0.0,
            -(cfg.slow_down_gain * violation).clamp(max=cfg.max_rate),
            torch.where(violation < -cfg.hysteresis_C, cfg.speed_up_rate, 0.0),
        )
        self._scale = torch.where(walking, (self._scale + step * dt).clamp(cfg.min_scale, 1.0), self._scale)
        at_floor = walking & (self._scale <= cfg.min_scale)
        unsafe = (at_floor | standing) & (violation > 0.0)
        self._unsafe_s = torch.where(unsafe, self._unsafe_s + dt, 0.0)
        due = self._unsafe_s >= cfg.fallback_delay_s
        emergency = hottest >= self.t_max - cfg.emergency_margin_C
        self._stopped_C = torch.where(walking, hottest.clamp(max=self.t_limit), self._stopped_C)
        cooled = ~walking & (hottest <= self._stopped_C - cfg.resume_margin_C)
        mode = torch.where(cooled, WALK, self._mode)
        mode = torch.where(due, (self._mode + (1 if cfg.stand else LIE)).clamp(max=LIE), mode)
        mode = torch.where(emergency, LIE, mode)
        self._unsafe_s.masked_fill_(mode != self._mode, 0.0)
        self._scale = torch.where(
            cooled & (mode == WALK), torch.full_like(self._scale, cfg.min_scale), self._scale
        )
        self._mode = mode
        scale = torch.where(mode == WALK, self._scale, 0.0)

        estimator = self.estimator
        self.state = GovernorState(
            scale=scale,
            mode=mode,
            violation_C=violation,
            predicted_peak_C=ahead.amax(dim=(1, 2)),
            joule_scale=estimator.joule_scale,
            joule_scale_pooled=estimator.joule_scale_pooled,
            ambient_C=estimator.ambient,
        )


def default_governor_path() -> Path:
    """The packaged A1 governor parameters (``legged_thermal.resources/robots/a1/governor.toml``)."""
    from legged_thermal.resources import resource_path

    return resource_path("robots", "a1", "governor.toml")


def load_governor_config(path: str | Path | None = None, overrides: list[str] = ()) -> GovernorConfig:  # type: ignore[assignment]
    """The governor's parameters: the dataclass defaults, the TOML file ``path`` (None: the packaged one),
    then ``key=VALUE`` overrides (``margin_C=1.5``, ``estimator.forgetting_s=600``).

    Raises:
        ConfigError: An unknown key (with the closest one), a wrong type or a value out of range.
        FileNotFoundError: ``path`` does not exist.
    """
    from legged_thermal.config import build

    return build(GovernorConfig, [path if path is not None else default_governor_path()], overrides)


def governor_config(args: argparse.Namespace) -> GovernorConfig | None:
    """The parameters that the flags of :func:`~legged_thermal.cli.add_governor_arguments` ask for, or None
    without ``--governor``.

    Raises:
        InputError: ``--governor-set`` without ``--governor``, or a bad file, key or value (one line).
    """
    if args.governor is None:
        if args.governor_set:
            from legged_thermal.errors import InputError

            raise InputError(f"--governor-set {args.governor_set[0]!r} needs --governor")
        return None
    return load_governor_config(args.governor or None, args.governor_set)


__all__ = [
    "LIE",
    "MODE_NAMES",
    "STAND",
    "WALK",
    "GovernorConfig",
    "GovernorState",
    "RestConfig",
    "ThermalGovernor",
    "default_governor_path",
    "governor_config",
    "load_governor_config",
]
