"""The heat that enters the thermal network's nodes [W], the one place the heat law is written.

Each motor: Q = joule_coeff * tau_rms^2 + driver_power + friction_torque * |joint speed| (the Joule heat,
the driver's constant power and the friction heat); each passive node (the PC) its constant power. The
network (:mod:`.network`), the online estimator (:mod:`.online`), the governor's prediction
(:mod:`.governor`) and the identification (:mod:`.sysid`) all take it from here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from .params import ThermalParams


def constant_heat(params: ThermalParams) -> torch.Tensor:
    """Heat that does not depend on the motion, per state node (n,) [W], float64.

    Motors get ``driver_power``, passive nodes their ``constant_power``.
    """
    passive = params.constant_power or (0.0,) * len(params.passive_names)
    return torch.tensor((params.driver_power,) * params.num_motors + tuple(passive), dtype=torch.float64)


def motor_heat(
    torque_sq: torch.Tensor,
    joint_speed: torch.Tensor,
    *,
    joule_coeff: float | torch.Tensor,
    friction_torque: float,
    out: torch.Tensor | None = None,
    abs_speed: torch.Tensor | None = None,
) -> torch.Tensor:
    """The heat of each motor that depends on the motion, ``joule_coeff tau_rms^2 + friction_torque |joint
    speed|`` (..., M) [W]; the driver's constant power is apart (:func:`constant_heat`).

    Args:
        torque_sq: Squared RMS torque over the step, tau_rms^2 (..., M) [(N m)^2].
        joint_speed: Joint speed (..., M) [rad/s]; its magnitude heats.
        joule_coeff: Joule coefficient k [W/(N m)^2], one or per motor (..., M).
        friction_torque: Friction torque [N m], the heat per joint speed [W/(rad/s)].
        out: Where the heat is written (``torque_sq`` itself may be); None: a new tensor.
        abs_speed: Where ``|joint_speed|`` is written; None: a new tensor.
    """
    heat = torch.mul(torque_sq, joule_coeff, out=out)
    return heat.add_(torch.abs(joint_speed, out=abs_speed), alpha=friction_torque)


__all__ = ["constant_heat", "motor_heat"]
