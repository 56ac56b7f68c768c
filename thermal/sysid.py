"""Identification of thermal-network parameters from measured motor temperature traces.

The discrete model (the same ZOH discretisation as :class:`~.network.ThermalNetwork`) is simulated in
float64 and the motor temperature error is minimised with :func:`scipy.optimize.least_squares`.

To keep the problem well posed the parameters are grouped and each group is fitted as one positive
scale factor (in log space) on the initial values:

- ``joule_coeff``: one group, the Joule coefficient.
- ``resistances``: one group per edge class, the pair of the endpoints' node kinds (see
  :attr:`ThermalParams.node_kinds`); for the A1: hip/thigh/calf to ambient, thigh--calf, hip--thigh,
  hip--PC, hip--hip, PC--ambient (8 groups).
- ``capacitances``: one group per node kind; for the A1: hip, thigh, calf, PC (4 groups).

Driver power, friction torque and the PC power are taken as known. Unmeasured (passive) nodes start at
the mean initial motor temperature unless given.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch

from .heat import constant_heat, motor_heat
from .network import discretize_zoh, state_space_matrices
from .params import ThermalEdge, ThermalParams

FIT_GROUPS = ("joule_coeff", "resistances", "capacitances")
"""The parameter families that :func:`fit_thermal_params` can fit."""


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit_thermal_params`."""

    params: ThermalParams
    """The fitted parameters."""
    scales: dict[str, float]
    """Fitted multiplier of each parameter group on its initial value, e.g. ``{"R hip -- ambient": 1.1}``."""
    rmse: float
    """Root-mean-square motor temperature error over all motors and samples [K]."""
    motor_rmse: dict[str, float]
    """Root-mean-square temperature error per motor [K]."""
    predicted: np.ndarray
    """Simulated motor temperatures with the fitted parameters (T, M) [C]."""
    success: bool
    """Whether the optimiser reported convergence."""
    message: str
    """The optimiser's message."""


def simulate_motor_temperatures(
    params: ThermalParams,
    dt: float,
    tau_rms: np.ndarray,
    joint_speed: np.ndarray,
    ambient: np.ndarray,
    initial_temperature: np.ndarray,
) -> np.ndarray:
    """Simulate one env in float64 (the identification model).

    Args:
        params: Network parameters.
        dt: Sample interval [s]; the input of sample k is held until sample k + 1.
        tau_rms: RMS torque per sample (T, M) [N m].
        joint_speed: Joint speed per sample (T, M) [rad/s].
        ambient: Ambient temperature per sample (T,) [C].
        initial_temperature: Temperatures of the capacitive nodes at sample 0 (n,) [C].

    Returns:
        Motor temperatures at every sample (T, M) [C], the first row the initial state.
    """
    F, G = state_space_matrices(params)
    A, B = (t.numpy() for t in discretize_zoh(F, G, dt))
    m, n = params.num_motors, params.num_states
    heat = np.broadcast_to(constant_heat(params).numpy(), (len(ambient), n)).copy()
    tau_sq = torch.as_tensor(tau_rms, dtype=torch.float64).square()
    speed = torch.as_tensor(joint_speed, dtype=torch.float64)
    motor = motor_heat(tau_sq, speed, joule_coeff=params.joule_coeff, friction_torque=params.friction_torque)
    heat[:, :m] += motor.numpy()
    forcing = heat @ B[:, :n].T + ambient[:, None] * B[:, n]
    states = np.empty((len(ambient), n))
    x = np.asarray(initial_temperature, dtype=np.float64)
    for k in range(len(ambient)):
        states[k] = x
        x = A @ x + forcing[k]
    return states[:, :m]


def parameter_groups(params: ThermalParams, fit: Sequence[str] = FIT_GROUPS) -> dict[str, list[int]]:
    """The groups fitted as one scale each, mapped to the indices they scale.

    Keys are ``"joule_coeff"``, ``"R <kind> -- <kind>"`` (indices into ``params.edges``) and
    ``"C <kind>"`` (indices into ``params.capacitances``). Kinds are ordered as the nodes first appear.
    """
    unknown = [name for name in fit if name not in FIT_GROUPS]
    if unknown:
        raise ValueError(f"unknown fit group(s) {unknown}; choose from {FIT_GROUPS}")
    kinds = params.node_kinds
    order = {kind: i for i, kind in reversed(list(enumerate(kinds[n] for n in params.node_names)))}
    groups: dict[str, list[int]] = {}
    if "joule_coeff" in fit:
        groups["joule_coeff"] = [0]
    if "resistances" in fit:
        for i, edge in enumerate(params.edges):
            pair = sorted((kinds[edge.node_a], kinds[edge.node_b]), key=order.__getitem__)
            groups.setdefault(f"R {pair[0]} -- {pair[1]}", []).append(i)
    if "capacitances" in fit:
        for i, name in enumerate(params.state_names):
            groups.setdefault(f"C {kinds[name]}", []).append(i)
    return groups


def scaled_params(
    params: ThermalParams, groups: dict[str, list[int]], scales: Sequence[float]
) -> ThermalParams:
    """``params`` with each group's values multiplied by its scale (groups from :func:`parameter_groups`)."""
    joule = params.joule_coeff
    resistances = [edge.resistance for edge in params.edges]
    capacitances = list(params.capacitances)
    for (name, indices), scale in zip(groups.items(), scales, strict=True):
        for i in indices:
            if name == "joule_coeff":
                joule *= scale
            elif name.startswith("R "):
                resistances[i] *= scale
            else:
                capacitances[i] *= scale
    edges = tuple(ThermalEdge(e.node_a, e.node_b, r) for e, r in zip(params.edges, resistances, strict=True))
    return replace(params, joule_coeff=joule, edges=edges, capacitances=tuple(capacitances))


def fit_thermal_params(
    times: np.ndarray,
    motor_temps: np.ndarray,
    tau_rms: np.ndarray,
    joint_speed: np.ndarray,
    ambient: np.ndarray | float,
    initial: ThermalParams,
    fit: Sequence[str] = FIT_GROUPS,
    *,
    passive_initial_temperature: float | None = None,
    max_scale: float = 10.0,
) -> FitResult:
    """Fit grouped parameters to one measured trace by least squares on the motor temperatures.

    Args:
        times: Sample times (T,), uniformly spaced [s].
        motor_temps: Measured motor temperatures (T, M) [C].
        tau_rms: RMS torque over each sample interval (T, M) [N m] (the last row is unused).
        joint_speed: Joint speed over each sample interval (T, M) [rad/s].
        ambient: Ambient temperature (T,) or a number [C].
        initial: Starting parameters; also fixes everything that is not fitted.
        fit: Parameter families to fit, a subset of :data:`FIT_GROUPS`.
        passive_initial_temperature: Initial temperature of the passive nodes [C]; None: the mean of
            the first motor temperatures.
        max_scale: Bound on each group's scale, within [1/max_scale, max_scale].

    Returns:
        The fit (see :class:`FitResult`).
    """
    from scipy.optimize import least_squares  # heavy; only needed here

    times = np.asarray(times, dtype=np.float64)
    measured = np.asarray(motor_temps, dtype=np.float64)
    tau = np.asarray(tau_rms, dtype=np.float64)
    speed = np.asarray(joint_speed, dtype=np.float64)
    amb = np.broadcast_to(np.asarray(ambient, dtype=np.float64), times.shape).copy()
    intervals = np.diff(times)
    if len(times) < 3 or not np.allclose(intervals, intervals[0], rtol=1e-6, atol=0.0) or intervals[0] <= 0:
        raise ValueError("times must be at least 3 increasing, uniformly spaced samples")
    m = initial.num_motors
    for label, array in (("motor_temps", measured), ("tau_rms", tau), ("joint_speed", speed)):
        if array.shape != (len(times), m):
            raise ValueError(f"{label} must have shape {(len(times), m)}, got {array.shape}")
    dt = float(intervals[0])
    passive0 = passive_initial_temperature
    if passive0 is None:
        passive0 = float(measured[0].mean())
    x0 = np.concatenate([measured[0], np.full(initial.num_states - m, passive0)])

    groups = parameter_groups(initial, fit)

    def residuals(log_scales: np.ndarray) -> np.ndarray:
        params = scaled_params(initial, groups, np.exp(log_scales))
        predicted = simulate_motor_temperatures(params, dt, tau, speed, amb, x0)
        return (predicted[1:] - measured[1:]).ravel()

    bound = math.log(max_scale)
    solution = least_squares(
        residuals, np.zeros(len(groups)), bounds=(-bound, bound), x_scale=0.1, diff_step=1e-6
    )
    scales = np.exp(solution.x)
    params = scaled_params(initial, groups, scales)
    predicted = simulate_motor_temperatures(params, dt, tau, speed, amb, x0)
    error = predicted[1:] - measured[1:]
    return FitResult(
        params=params,
        scales={name: float(s) for name, s in zip(groups, scales, strict=True)},
        rmse=float(np.sqrt(np.mean(error**2))),
        motor_rmse={
            name: float(np.sqrt(np.mean(error[:, i] ** 2))) for i, name in enumerate(initial.motor_names)
        },
        predicted=predicted,
        success=bool(solution.success),
        message=str(solution.message),
    )


__all__ = [
    "FIT_GROUPS",
    "FitResult",
    "fit_thermal_params",
    "parameter_groups",
    "scaled_params",
    "simulate_motor_temperatures",
]
