"""Online identification of each motor's Joule coefficient and the ambient temperature, while walking.

:mod:`.sysid` fits grouped parameters to a whole recorded trace; this is its recursive counterpart for a
running robot (the thermal governor, :mod:`.governor`), batched over robots. The network's structure,
heat capacities and resistances are taken as known (the parameter file's); per robot it estimates

- each motor's Joule scale theta_i, the factor on the file's Joule coefficient (``joule_scale`` of
  :data:`~.network.ENV_PARAMETERS`: above 1 the motor heats faster than the model),
- the ambient temperature T_amb [C],
- the offset of the initial state from its assumed value delta_0 (n,) [K]: the first readings are
  quantised, and the passive nodes (the PC) are not measured and start at the mean motor reading.

The discrete model is linear in all three, so the motor temperatures the model predicts from the start
are an affine function of the parameters (an output-error model, like :func:`.sysid.fit_thermal_params`,
but without iterating)::

    x(k) = x_b(k) + S(k) theta + s_a(k) T_amb + A^k delta_0

with the known part x_b (driver, friction and PC heat from the assumed initial state) and the
sensitivities S (n, M) to each motor's Joule heat and s_a (n,) to the ambient, each advanced with the
network's ZOH step. The measured motor temperatures are regressed on them by least squares with
exponential forgetting (normal equations, ``forgetting_s``) and a Gaussian prior on every parameter
(its weight against the data set by the reading's noise and its correlation time), solved every
``solve_every_s``. Fitting the model's output rather than its one-step change is what makes quantised
readings (1 C on the A1) usable: the error of a reading does not grow when divided by a 20 ms step.

``joule_scale_pooled``: the same fit with one theta for all motors, the information-weighted summary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from legged_thermal.config import check_fields
from legged_thermal.masks import assign_rows, rows

from .heat import constant_heat, motor_heat
from .network import discretize_zoh, state_space_matrices
from .params import ThermalParams


@dataclass(frozen=True)
class EstimatorConfig:
    """The online fit's priors, noise model and memory (``[estimator]`` of the governor's TOML)."""

    ambient_prior_C: float = 25.0
    """Prior mean of the ambient temperature [C]: what the robot is told, not measured."""
    ambient_prior_sd_C: float = 5.0
    """Prior standard deviation of the ambient temperature [K]."""
    joule_scale_prior_sd: float = 1.0
    """Prior standard deviation of the robot's common Joule scale around 1 [-]: weak, the mismatch to
    find may be tens of percent."""
    joule_scale_spread_sd: float = 0.2
    """Prior standard deviation of each motor's Joule scale around the robot's common one [-]: the
    motors of one robot are alike. Without it each motor's scale would be pulled to 1 alone, and the
    fit would rather move the ambient, which shifts every motor's heat at once."""
    initial_motor_sd_C: float = 0.5
    """Prior standard deviation of each motor's initial temperature around its first reading [K]: the
    reading's quantum (1 C) at most half off."""
    initial_passive_sd_C: float = 5.0
    """Prior standard deviation of each passive node's (the PC's) initial temperature around the mean
    first motor reading [K]: it is not measured."""
    measurement_noise_C: float = 0.3
    """Standard deviation of a reading's error [K]: 1 C quantisation gives 1/sqrt(12) = 0.29."""
    noise_correlation_s: float = 10.0
    """Correlation time of the reading's error [s]: a quantised reading stays wrong in the same way
    until the temperature crosses the next quantum, so samples closer than this are not independent."""
    forgetting_s: float = 900.0
    """Time constant of the exponential forgetting of old samples [s]; 0: none (all samples alike)."""
    solve_every_s: float = 1.0
    """Period of solving the normal equations for new estimates [s]."""
    joule_scale_bounds: tuple[float, float] = (0.25, 4.0)
    """The Joule scales the estimate is clipped to [-]."""

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=(
                "ambient_prior_sd_C",
                "joule_scale_prior_sd",
                "joule_scale_spread_sd",
                "initial_motor_sd_C",
                "initial_passive_sd_C",
                "measurement_noise_C",
                "solve_every_s",
            ),
            non_negative=("noise_correlation_s", "forgetting_s"),
            ordered=("joule_scale_bounds",),
        )
        if not self.joule_scale_bounds[0] > 0.0:
            raise ValueError(f"joule_scale_bounds must be positive, got {self.joule_scale_bounds}")


class OnlineThermalEstimator:
    """Per-robot estimates of the Joule scales and the ambient, updated from each control step's readings.

    Args:
        params: The network (the file's parameters: the model the estimates scale).
        num_envs: Robots N.
        dt: Period of :meth:`update` [s] (the control step).
        config: Priors and memory.
        device: Where the (float64) buffers live.

    Attributes:
        joule_scale: Estimated Joule scale per motor (N, M) [-], clipped to ``joule_scale_bounds``.
        joule_scale_pooled: One Joule scale for all motors (N,) [-].
        ambient: Estimated ambient temperature (N,) [C].
        state: The model's node temperatures with the current estimates (N, n) [C] (motors, then
            passive nodes), smooth where the readings are quantised.
    """

    def __init__(
        self,
        params: ThermalParams,
        num_envs: int,
        *,
        dt: float,
        config: EstimatorConfig = EstimatorConfig(),
        device: str | torch.device = "cpu",
    ) -> None:
        self.params, self.config, self.dt = params, config, float(dt)
        self.num_envs, self.device = num_envs, torch.device(device)
        m, n = params.num_motors, params.num_states
        self._m, self._n = m, n
        f64 = {"dtype": torch.float64, "device": self.device}
        F, G = state_space_matrices(params)
        A, B = discretize_zoh(F, G, self.dt)
        self._A = A.to(**f64)
        self._A_T = A.mT.contiguous().to(**f64)
        self._B_motor = B[:, :m].to(**f64)  # (n, M): a motor's heat [W] into every node
        self._B_const = (B[:, :n] @ constant_heat(params)).to(**f64)
        self._B_ambient = B[:, n].to(**f64)
        self._joule = params.joule_coeff
        self._friction = params.friction_torque
        self._forget = 1.0 if config.forgetting_s <= 0.0 else math.exp(-self.dt / config.forgetting_s)
        self._weight = self.dt / (max(config.noise_correlation_s, self.dt) * config.measurement_noise_C**2)
        self._solve_steps = max(1, round(config.solve_every_s / self.dt))
        num = m + 1 + n  # theta, T_amb, delta_0
        sd = torch.tensor(
            [config.ambient_prior_sd_C]
            + [config.initial_motor_sd_C] * m
            + [config.initial_passive_sd_C] * (n - m),
            **f64,
        )
        self._prior_precision = torch.zeros(num, num, **f64)
        # theta_i = common + spread_i: covariance spread^2 I + common^2 (all ones).
        joule_covariance = config.joule_scale_spread_sd**2 * torch.eye(m, **f64)
        joule_covariance += config.joule_scale_prior_sd**2
        self._prior_precision[:m, :m] = torch.linalg.inv(joule_covariance)
        self._prior_precision[m:, m:] = torch.diag(sd**-2)
        self._prior_mean = torch.cat([torch.ones(m, **f64), torch.tensor([config.ambient_prior_C], **f64)])
        self._prior_mean = torch.cat([self._prior_mean, torch.zeros(n, **f64)])
        pooled = torch.zeros(num, num - m + 1, **f64)  # parameters -> (theta shared, T_amb, delta_0)
        pooled[:m, 0] = 1.0
        pooled[m:, 1:] = torch.eye(num - m, **f64)
        self._pooled = pooled

        self._base = torch.zeros(num_envs, n, **f64)
        self._joule_sensitivity = torch.zeros(num_envs, n, m, **f64)
        self._ambient_sensitivity = torch.zeros(num_envs, n, **f64)
        self._initial_sensitivity = torch.zeros(num_envs, n, n, **f64)
        self._information = torch.zeros(num_envs, num, num, **f64)
        self._projection = torch.zeros(num_envs, num, **f64)
        self._parameters = self._prior_mean.repeat(num_envs, 1)
        self._steps = 0
        self.joule_scale = torch.ones(num_envs, m, **f64)
        self.joule_scale_pooled = torch.ones(num_envs, **f64)
        self.ambient = torch.full((num_envs,), config.ambient_prior_C, **f64)
        self.state = torch.zeros(num_envs, n, **f64)

    def reset(self, env_mask: torch.Tensor, motor_temperature: torch.Tensor) -> None:
        """Start the fit of the robots in ``env_mask`` (N,) bool afresh from their readings (N, M) [C];
        the passive nodes are assumed at the mean reading (the robot has been on a while)."""
        reading = motor_temperature.to(self._base)
        x0 = torch.cat([reading, reading.mean(dim=1, keepdim=True).expand(-1, self._n - self._m)], dim=1)
        mask = env_mask.to(self.device)
        assign_rows(self._base, mask, x0)
        assign_rows(self.state, mask, x0)
        for buffer in (
            self._joule_sensitivity,
            self._ambient_sensitivity,
            self._information,
            self._projection,
        ):
            buffer.masked_fill_(rows(mask, buffer), 0.0)
        assign_rows(
            self._initial_sensitivity, mask, torch.eye(self._n, dtype=torch.float64, device=self.device)
        )
        assign_rows(self._parameters, mask, self._prior_mean)
        self.joule_scale_pooled.masked_fill_(mask, 1.0)
        self._publish(mask)

    def update(
        self, motor_temperature: torch.Tensor, tau_rms: torch.Tensor, joint_speed: torch.Tensor
    ) -> None:
        """Add one control step: its RMS torques (N, M) [N m] and joint speeds (N, M) [rad/s], and the
        readings (N, M) [C] at its end."""
        tau_sq, speed = tau_rms.to(self._base).square(), joint_speed.to(self._base)
        # The motor heat is linear in theta: its friction part is known (theta = 0), its Joule part is
        # theta times the file's.
        friction = motor_heat(tau_sq, speed, joule_coeff=0.0, friction_torque=self._friction)
        joule_heat = motor_heat(tau_sq, speed, joule_coeff=self._joule, friction_torque=0.0)
        # Advance the known part and the sensitivities with this step's input (x <- A x + B u).
        self._base = self._base @ self._A_T + friction @ self._B_motor.T + self._B_const
        joule_heat = joule_heat.unsqueeze(1)  # (N, 1, M): heat per unit theta [W]
        self._joule_sensitivity = self._A @ self._joule_sensitivity + self._B_motor * joule_heat
        self._ambient_sensitivity = self._ambient_sensitivity @ self._A_T + self._B_ambient
        self._initial_sensitivity = self._A @ self._initial_sensitivity
        m = self._m
        regressors = torch.cat(
            [
                self._joule_sensitivity[:, :m],
                self._ambient_sensitivity[:, :m, None],
                self._initial_sensitivity[:, :m],
            ],
            dim=2,
        )  # (N, M, parameters)
        error = motor_temperature.to(self._base) - self._base[:, :m]
        self._information.mul_(self._forget).baddbmm_(regressors.mT, regressors, alpha=self._weight)
        self._projection.mul_(self._forget)
        self._projection += self._weight * (regressors.mT @ error.unsqueeze(-1)).squeeze(-1)
        self._steps += 1
        if self._steps % self._solve_steps == 0:
            self._solve()
        self.state = self._model_state()

    def _solve(self) -> None:
        """New estimates from the normal equations and the prior (all robots)."""
        precision = self._information + self._prior_precision
        rhs = self._projection + self._prior_mean @ self._prior_precision
        self._parameters = torch.linalg.solve(precision, rhs)
        pooled = self._pooled
        pooled_rhs = rhs @ pooled
        pooled_fit = torch.linalg.solve(pooled.T @ precision @ pooled, pooled_rhs)
        lo, hi = self.config.joule_scale_bounds
        self.joule_scale_pooled = pooled_fit[:, 0].clamp(lo, hi)
        self._publish(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))

    def _publish(self, mask: torch.Tensor) -> None:
        """``joule_scale`` and ``ambient`` of the robots in ``mask`` from the current parameters."""
        lo, hi = self.config.joule_scale_bounds
        assign_rows(self.joule_scale, mask, self._parameters[:, : self._m].clamp(lo, hi))
        assign_rows(self.ambient, mask, self._parameters[:, self._m])

    def _model_state(self) -> torch.Tensor:
        """The model's node temperatures with the current estimates (N, n) [C]."""
        m = self._m
        theta, ambient, initial = (
            self._parameters[:, :m],
            self._parameters[:, m],
            self._parameters[:, m + 1 :],
        )
        x = self._base + (self._joule_sensitivity @ theta.unsqueeze(-1)).squeeze(-1)
        x = x + self._ambient_sensitivity * ambient.unsqueeze(-1)
        return x + (self._initial_sensitivity @ initial.unsqueeze(-1)).squeeze(-1)


__all__ = ["EstimatorConfig", "OnlineThermalEstimator"]
