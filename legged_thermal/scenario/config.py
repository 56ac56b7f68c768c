"""What the robots are asked to do in an evaluation, and the task config overrides that set a task up for it.

:class:`Scenario` is the request; :func:`scenario_overrides` turns a training task into it (one command
for the whole run, the ground, the model, the initial and ambient temperatures, randomisation off but the
thermal scalings of :data:`THERMAL_SCALES`); :func:`controller_overrides` sets the controller from a
``policy.json``, as a user with only the export would. Light to import: no torch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from legged_thermal.thermal.governor import GovernorConfig

TERRAINS = ("flat", "rough")
"""The grounds of a :class:`Scenario`."""
THERMAL_SCALES = {
    "joule_scale": "thermal_joule_scale",
    "capacitance_scale": "thermal_capacitance_scale",
    "ambient_resistance_scale": "thermal_ambient_resistance_scale",
}
"""The :class:`Scenario` fields that scale the thermal network, and the randomisation term that applies each
(with the range [F, F] at startup, every robot and motor alike)."""


@dataclass(frozen=True)
class Scenario:
    """What the robots are asked to do, and in which simulator."""

    minutes: float = 30.0
    """Simulated duration [min]."""
    payload: float = 3.0
    """Payload mass on the back [kg]."""
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.03)
    """Shift of the trunk's centre of mass by the payload [m] (3 kg strapped on top of a 4.7 kg trunk)."""
    command: tuple[float, float, float] = (1.0, 0.0, 0.0)
    """v_x, v_y [m/s], yaw rate [rad/s]."""
    ambient: float = 25.0
    """Ambient temperature [C]."""
    init_temp: float = 35.0
    """Initial temperature of every motor and the PC [C]."""
    t_protect: float | None = None
    """Protection temperature [C]; None = the policy's T_max."""
    num_envs: int = 16
    """Robots evaluated in parallel (different noise seeds)."""
    warmup_s: float = 3.0
    """Start-up time excluded from the tracking statistics [s]."""
    seed: int = 0
    """Seed of the simulator and sensor noise."""
    stop_when_all_stopped: bool = True
    """End early once every robot has stopped."""
    backend: str = "newton"
    """Simulator: ``newton`` (Warp, batched) or ``mujoco`` (plain MuJoCo, CPU only)."""
    terrain: str = "flat"
    """Ground: ``flat`` (the plane) or ``rough`` (the training heightfield, periodic, with every robot
    moved back by whole periods when it walks off the tile, so that it stays on it for any duration)."""
    robot: str = "a1"
    """The robot's model (``SimConfig.robot``): ``a1``, the project's, or ``a1_menagerie``, MuJoCo Menagerie's
    (plain MuJoCo only: the sim-to-sim check)."""
    joule_scale: float = 1.0
    """Factor on every motor's Joule coefficient k [-]: above 1 the motors heat faster than the model."""
    capacitance_scale: float = 1.0
    """Factor on every motor's heat capacity [-]."""
    ambient_resistance_scale: float = 1.0
    """Factor on every motor's thermal resistance to the ambient [-]."""
    governor: GovernorConfig | None = None
    """The run-time thermal governor between the command and the policy (:mod:`.governed`); None: the
    command as given."""

    def __post_init__(self) -> None:
        from legged_thermal.config import check_fields
        from legged_thermal.sim.robot import ROBOT_MODELS

        check_fields(self, positive=("minutes", "num_envs"), non_negative=("payload", "warmup_s"))
        check_fields(self, positive=tuple(THERMAL_SCALES))
        if self.terrain not in TERRAINS:
            raise ValueError(f"Scenario.terrain must be one of {', '.join(TERRAINS)}, got {self.terrain!r}")
        if self.robot not in ROBOT_MODELS:
            raise ValueError(f"Scenario.robot must be one of {', '.join(ROBOT_MODELS)}, got {self.robot!r}")

    @property
    def vx(self) -> float:
        """Forward command [m/s]."""
        return self.command[0]


def scenario_overrides(scenario: Scenario) -> list[str]:
    """Config overrides that turn a training task into the evaluation scenario."""
    from legged_thermal.envs.randomisation import RANDOMISATION_TERMS
    from legged_thermal.sim.config import SimConfig

    vx, vy, yaw = scenario.command
    ground = ['sim.terrain="plane"']
    if scenario.terrain == "rough":
        ground = ['sim.terrain="heightfield"', "sim.terrain_wrap=true"]
    # The evaluation's own grid, whatever the task trains on: the default spacing (plain MuJoCo computes in
    # double precision, where the spread is no matter).
    ground.append(f"sim.env_spacing={SimConfig.env_spacing}")
    return [
        f"env.num_envs={scenario.num_envs}",
        f"seed={scenario.seed}",
        *ground,
        f'sim.robot="{scenario.robot}"',
        f"env.episode_length_s={scenario.minutes * 60.0 + 60.0}",
        f"env.commands.lin_vel_x=[{vx}, {vx}]",
        f"env.commands.lin_vel_y=[{vy}, {vy}]",
        f"env.commands.ang_vel_yaw=[{yaw}, {yaw}]",
        "env.commands.resample_time_s=0.0",
        "env.commands.standing_fraction=0.0",
        "env.commands.turning_fraction=0.0",
        "env.commands.small_command_threshold=0.0",
        f"env.thermal.initial_temperature={scenario.init_temp}",
        f"env.thermal.ambient={scenario.ambient}",
        *[f"randomisation.{name}.enabled=false" for name in RANDOMISATION_TERMS.names()],
        *thermal_scale_overrides(scenario),
    ]


def thermal_scale_overrides(scenario: Scenario) -> list[str]:
    """Overrides that scale the thermal network as ``scenario`` says (:data:`THERMAL_SCALES`); none for a
    factor of 1, so that the nominal scenario keeps the network that all envs share."""
    overrides = []
    for name, term in THERMAL_SCALES.items():
        factor = getattr(scenario, name)
        if factor != 1.0:
            overrides += [
                f"randomisation.{term}.enabled=true",
                f'randomisation.{term}.mode="startup"',
                f"randomisation.{term}.range=[{factor!r}, {factor!r}]",
            ]
    return overrides


def controller_overrides(spec: dict[str, Any]) -> list[str]:
    """Task config overrides that set the controller from a ``policy.json`` spec.

    Args:
        spec: The spec of :func:`legged_thermal.learning.export.read_policy_spec`.

    Returns:
        ``--set`` strings: PD gains, torque limit, physics step, substeps per control period, action
        scale and clip.
    """
    decimation = round(spec["control_period_s"] / spec["sim_dt_s"])
    return [
        f"sim.kp={spec['kp']!r}",
        f"sim.kd={spec['kd']!r}",
        f"sim.torque_limit={spec['torque_limit_Nm']!r}",
        f"sim.sim_dt={spec['sim_dt_s']!r}",
        f"sim.decimation={decimation}",
        f"env.action_scale={spec['action_scale']!r}",
        f"env.action_clip={spec['action_clip']!r}",
    ]


__all__ = [
    "TERRAINS",
    "THERMAL_SCALES",
    "Scenario",
    "controller_overrides",
    "scenario_overrides",
    "thermal_scale_overrides",
]
