"""The motor-temperature control barrier function (paper eq. 7, 8) in the project's units.

Time is in minutes here: dT/dt in [K/min] and gamma_T in [1/min] (docs/THERMAL.md#barrier-units: with seconds
the barrier would almost never be active). Only torch is imported, so reward code can use this module
without the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

SECONDS_PER_MINUTE = 60.0


@dataclass(frozen=True)
class CBFConfig:
    """T_max, the barrier's clip band and the reference condition of gamma_T (eq. 8).

    The one place these temperatures are set: a task's ``env.thermal.barrier``
    (:class:`legged_thermal.envs.config.ThermalEnvConfig`) is this dataclass, and the env builds its
    thermal network, so gamma_T, with it.
    """

    t_max: float = 60.0
    """Protection temperature T_max [C]: the barrier's limit, the overheat flag of the telemetry and the
    ``t_max_C`` that ``policy.json`` gives the evaluations (in every task, whatever the CBF weight)."""
    t_clip_min: float = 55.0
    """Lower clip of the temperature in the barrier, T_min^clip [C]."""
    t_clip_max: float = 65.0
    """Upper clip of the temperature in the barrier, T_max^clip [C]; also the node temperature of the
    eq. 8 reference state."""
    reference_ambient: float = 25.0
    """Ambient temperature of the eq. 8 reference state [C]."""
    include_constant_heat: bool = True
    """Whether the eq. 8 reference input keeps the constant heat (driver power, PC power): "zero input"
    then means zero torque and zero joint speed, as on the robot. False drops all heat (u = 0)."""
    margin: float = 0.0
    """[K] The barrier keeps the motors this far under T_max: it judges every motor as ``margin`` hotter
    than it is, so its limit and its clip band lie ``margin`` lower, while T_max stays the protection
    temperature (docs/THERMAL.md#a-margin-under-the-protection). gamma_T is the unshifted band's."""

    def __post_init__(self) -> None:
        if not self.t_clip_min <= self.t_max < self.t_clip_max:
            raise ValueError(
                f"CBFConfig needs t_clip_min <= t_max < t_clip_max [C], got t_clip_min={self.t_clip_min}, "
                f"t_max={self.t_max}, t_clip_max={self.t_clip_max}"
            )
        if self.margin < 0.0 or (self.margin > 0.0 and self.margin >= self.t_max - self.t_clip_min):
            raise ValueError(
                f"CBFConfig needs 0 <= margin < t_max - t_clip_min [K] (the barrier's limit inside its clip "
                f"band), got margin={self.margin}, t_max={self.t_max}, t_clip_min={self.t_clip_min}"
            )


def cbf_barrier(
    temperature: torch.Tensor,
    dTdt_K_per_s: torch.Tensor,
    gamma_T_per_min: float,
    config: CBFConfig,
) -> torch.Tensor:
    """Per-motor barrier value ``-dT/dt + gamma_T (T_max - clip(T + margin))`` (paper eq. 7 with the clip;
    the paper's margin is 0).

    The constraint holds where the value is >= 0; the reward term penalises ``min(value, 0)``.

    Args:
        temperature: Motor temperatures (..., M) [C].
        dTdt_K_per_s: Motor temperature derivatives (..., M) [K/s]; converted to [K/min] here.
        gamma_T_per_min: Barrier rate gamma_T [1/min].
        config: T_max and the clip band.

    Returns:
        Barrier values (..., M) [K/min].
    """
    clipped = (temperature + config.margin).clamp(config.t_clip_min, config.t_clip_max)
    return gamma_T_per_min * (config.t_max - clipped) - SECONDS_PER_MINUTE * dTdt_K_per_s


def zero_torque_rate_at_clip_max(
    A: torch.Tensor,
    B: torch.Tensor,
    dt: float,
    num_motors: int,
    constant_heat: torch.Tensor,
    config: CBFConfig,
) -> torch.Tensor:
    """dT0/dt of eq. 8: the motors' rate of change over one step from the clip reference state [K/min].

    The reference state has every capacitive node at ``t_clip_max`` and the ambient at
    ``reference_ambient``; the input is the constant heat (or nothing, see :class:`CBFConfig`).

    Args:
        A: Discrete state matrix A(h) (n, n).
        B: Discrete input matrix B(h) (n, n + 1); inputs are node heat [W] then ambient [C].
        dt: Step h of A and B [s].
        num_motors: Number of motor nodes (the first rows).
        constant_heat: Constant heat per state node (n,) [W].
        config: Reference temperatures.

    Returns:
        dT0/dt per motor (num_motors,) [K/min], ``((A - I) x_clip + B u0) / h``.
    """
    n = A.shape[0]
    x_clip = torch.full((n,), config.t_clip_max, dtype=A.dtype)
    heat = constant_heat.to(A.dtype) if config.include_constant_heat else torch.zeros(n, dtype=A.dtype)
    u0 = torch.cat([heat, torch.tensor([config.reference_ambient], dtype=A.dtype)])
    x_next = A @ x_clip + B @ u0
    return (x_next - x_clip)[:num_motors] / dt * SECONDS_PER_MINUTE


def derive_gamma_T(rate_at_clip_max: torch.Tensor, config: CBFConfig) -> float:
    """The largest gamma_T for which eq. 8 holds for every motor [1/min].

    Eq. 8 with the sign fix: -dT0_i/dt + gamma_T (T_max - T_clip_max) >= 0 for all motors i. With
    T_max < T_clip_max this gives gamma_T <= (-dT0_i/dt) / (T_clip_max - T_max).

    Args:
        rate_at_clip_max: dT0/dt per motor [K/min] (:func:`zero_torque_rate_at_clip_max`).
        config: Reference temperatures.

    Raises:
        ValueError: If a motor does not cool in the reference state (no positive gamma_T exists).
    """
    cooling = -rate_at_clip_max
    if bool((cooling <= 0).any()):
        raise ValueError(f"a motor does not cool at T_clip_max with zero torque: dT0/dt {rate_at_clip_max}")
    return float(cooling.min()) / (config.t_clip_max - config.t_max)


__all__ = ["CBFConfig", "cbf_barrier", "derive_gamma_T", "zero_torque_rate_at_clip_max"]
