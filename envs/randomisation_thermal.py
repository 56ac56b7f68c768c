"""The thermal network's randomisation terms, beyond the paper's table 1 (docs/THERMAL.md, "Randomised
parameters").

Factors on the parameter file's values, per env and motor, so that a policy meets motors that heat and cool
otherwise than the model. Off in these defaults, switched on by the task files (with their ranges and
reasons). Startup mode by default: each robot keeps its motors and the N robots span the range, and the
network discretises every env's (A, B) once; in reset mode its batched matrix exponential would run in
every control step (for the envs reset in it), in interval mode at each interval.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from legged_thermal.config import FieldValueError
from legged_thermal.envs.randomisation_base import (
    RANDOMISATION_TERMS,
    Mode,
    RandomisationParams,
    RandomisationTerm,
)

if TYPE_CHECKING:
    import torch

    from legged_thermal.envs.a1_thermal import A1ThermalEnv


@dataclass(frozen=True)
class ThermalScaleParams(RandomisationParams):
    enabled: bool = False
    mode: Mode = "startup"
    range: tuple[float, float] = (1.0, 1.0)
    """Factor on the parameter file's value, per motor [-]."""
    nominal: float | None = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.range[0] > 0.0:
            raise FieldValueError(type(self).__name__, "range", list(self.range), "factors > 0")


class ThermalScale(RandomisationTerm):
    """A per-motor factor on one parameter of the thermal network [-] (the network's ``parameter``)."""

    Params: ClassVar[type[RandomisationParams]] = ThermalScaleParams
    shape = (12,)
    parameter: ClassVar[str]
    """The keyword of :meth:`~legged_thermal.thermal.network.ThermalNetwork.set_env_parameters`."""

    def __call__(self, env: A1ThermalEnv, env_mask: torch.Tensor) -> torch.Tensor:
        scale = self.sample(env.num_envs, env.device)
        env.thermal.set_env_parameters(env_mask, **{self.parameter: scale})
        return scale


@dataclass(frozen=True)
class ThermalJouleScaleParams(ThermalScaleParams):
    range: tuple[float, float] = (0.6, 1.4)
    """Factor on each motor's Joule coefficient k (calibrated on the baseline) [-]."""


@RANDOMISATION_TERMS.register("thermal_joule_scale")
class ThermalJouleScale(ThermalScale):
    """Each motor's Joule heat k tau_rms^2 as a multiple of the model's [-]."""

    Params = ThermalJouleScaleParams
    parameter = "joule_scale"


@dataclass(frozen=True)
class ThermalDriverPowerScaleParams(ThermalScaleParams):
    range: tuple[float, float] = (0.5, 2.0)
    """Factor on each motor's constant driver heat [-]."""


@RANDOMISATION_TERMS.register("thermal_driver_power_scale")
class ThermalDriverPowerScale(ThermalScale):
    """Each motor's constant driver heat as a multiple of the model's [-]."""

    Params = ThermalDriverPowerScaleParams
    parameter = "driver_power_scale"


@dataclass(frozen=True)
class ThermalCapacitanceScaleParams(ThermalScaleParams):
    range: tuple[float, float] = (0.75, 1.25)
    """Factor on each motor's heat capacity [-]."""


@RANDOMISATION_TERMS.register("thermal_capacitance_scale")
class ThermalCapacitanceScale(ThermalScale):
    """Each motor's heat capacity as a multiple of the model's [-]."""

    Params = ThermalCapacitanceScaleParams
    parameter = "capacitance_scale"


@dataclass(frozen=True)
class ThermalAmbientResistanceScaleParams(ThermalScaleParams):
    range: tuple[float, float] = (0.75, 1.25)
    """Factor on the resistance of each motor's edge to the ambient [-]."""


@RANDOMISATION_TERMS.register("thermal_ambient_resistance_scale")
class ThermalAmbientResistanceScale(ThermalScale):
    """Each motor's thermal resistance to the ambient as a multiple of the model's [-] (the edges between
    nodes keep theirs)."""

    Params = ThermalAmbientResistanceScaleParams
    parameter = "ambient_resistance_scale"
