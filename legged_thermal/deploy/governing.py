"""The run-time thermal governor on the robot: :class:`~legged_thermal.thermal.governor.ThermalGovernor` for
one robot at the controller's control period, fed with what the A1 reports.

Each control period the controller gives it the motors' temperatures (whole degrees on the A1), the RMS of
the motors' estimated torques over the period's low-level states (``tauEst``) and their mean joint speed,
in the policy's joint order; it returns the factor on the operator's command and says whether the robot
should lie down (:attr:`RobotGovernor.lying`: the controller then lies it down, damps and stands it up
again once the governor lets it walk, :mod:`legged_thermal.deploy.controller`). Its thermal network and
barrier are those of the policy's task (``policy.json``'s ``task``: its ``env.thermal``), and its T_max the
controller's overheat threshold, ``t_max_C`` minus ``safety.temperature_margin_C``: the governor acts
before that fault would end the run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from legged_thermal.thermal.cbf import CBFConfig
from legged_thermal.thermal.governor import LIE, GovernorConfig, RestConfig, ThermalGovernor
from legged_thermal.thermal.params import ThermalParams


class RobotGovernor:
    """The thermal governor of one robot (see the module docstring).

    Args:
        params: The thermal network's parameters (the policy's task's).
        barrier: The task's barrier config, from which gamma_T follows.
        control_period_s: The controller's control period [s].
        t_max_C: The temperature no motor may reach [C].
        config: The governor's parameters.
    """

    def __init__(
        self,
        params: ThermalParams,
        barrier: CBFConfig,
        control_period_s: float,
        t_max_C: float,
        config: GovernorConfig,
    ) -> None:
        self.governor = ThermalGovernor.for_barrier(
            params, barrier, 1, dt=control_period_s, t_max=t_max_C, config=config
        )
        self.rest: RestConfig = config.rest
        """How the controller lies the robot down and stands it up again."""
        self._started = False

    def update(
        self, motor_temperature_C: np.ndarray, tau_rms_Nm: np.ndarray, joint_speed: np.ndarray
    ) -> float:
        """One control period: the readings at its end [C], the RMS torques [N m] and mean joint speeds
        [rad/s] over it, (12,) each in the policy's joint order. Returns the factor on the command [0, 1]."""
        temperature = torch.as_tensor(np.asarray(motor_temperature_C, dtype=float)).view(1, -1)
        if not self._started:
            self.governor.reset(torch.ones(1, dtype=torch.bool), temperature)
            self._started = True
        tau = torch.as_tensor(np.asarray(tau_rms_Nm, dtype=float)).view(1, -1)
        speed = torch.as_tensor(np.asarray(joint_speed, dtype=float)).view(1, -1)
        return float(self.governor.update(temperature, tau, speed)[0])

    @property
    def lying(self) -> bool:
        """The governor wants the robot lying down (its mode ``lie``)."""
        return int(self.governor.state.mode[0]) == LIE


def robot_governor(policy: str | Path, safety: Any, config: GovernorConfig) -> RobotGovernor:
    """The governor of the policy ``policy`` (its ``policy.pt`` or folder): its task and control period,
    T_max the controller's overheat threshold (``safety``: the
    :class:`~legged_thermal.deploy.safety.SafetyConfig`).

    Raises:
        FileNotFoundError, InputError: ``policy.pt`` or ``policy.json`` missing or not a policy's spec.
    """
    from legged_thermal.config import build
    from legged_thermal.deploy.observation import load_deploy_spec
    from legged_thermal.envs.config import ThermalEnvConfig
    from legged_thermal.envs.tasks import TASKS
    from legged_thermal.learning.export import read_policy_spec

    _, spec = load_deploy_spec(policy)
    task = read_policy_spec(policy)[1].get("task", "a1_thermal")
    thermal = build(ThermalEnvConfig, TASKS.get(task).files(), section="env.thermal")
    t_max = spec.t_max_C - safety.temperature_margin_C
    return RobotGovernor(thermal.load_params(), thermal.barrier, spec.control_period_s, t_max, config)


__all__ = ["RobotGovernor", "robot_governor"]
