"""Domain randomisation terms: the paper's table 1 and the actuator and joint terms, one registered class
each, and the manager that runs them.

What a term is, its ``mode`` and its parameters: :mod:`legged_thermal.envs.randomisation_base`. This module
imports the thermal network's terms (:mod:`legged_thermal.envs.randomisation_thermal`), so that
:data:`RANDOMISATION_TERMS` imported from here holds every term.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import torch

from legged_thermal.envs import randomisation_thermal as _thermal  # noqa: F401  (registers its terms)
from legged_thermal.envs.randomisation_base import (
    RANDOMISATION_TERMS,
    Mode,
    RandomisationParams,
    RandomisationTerm,
)
from legged_thermal.masks import assign_rows, masked_mean

if TYPE_CHECKING:
    from legged_thermal.envs.a1_thermal import A1ThermalEnv


class SimSetterTerm(RandomisationTerm):
    """A term whose samples go as they are to one setter of the simulator, ``setter(env_mask, samples)``."""

    setter: ClassVar[str]
    """The name of the :class:`~legged_thermal.sim.backend.SimBackend` method, e.g. ``set_friction``."""

    def __call__(self, env: A1ThermalEnv, env_mask: torch.Tensor) -> torch.Tensor:
        samples = self.sample(env.num_envs, env.device)
        getattr(env.sim, self.setter)(env_mask, samples)
        return samples


@dataclass(frozen=True)
class PayloadMassParams(RandomisationParams):
    mode: Mode = "startup"
    range: tuple[float, float] = (0.0, 4.0)
    """Extra mass on the trunk [kg]."""
    nominal: float | None = 0.0


@RANDOMISATION_TERMS.register("payload_mass")
class PayloadMass(RandomisationTerm):
    """Payload on the trunk [kg]."""

    Params = PayloadMassParams

    def __call__(self, env: A1ThermalEnv, env_mask: torch.Tensor) -> torch.Tensor:
        mass = self.sample(env.num_envs, env.device)
        assign_rows(env.payload_mass, env_mask, mass)
        env.sim.set_payload(env_mask, env.payload_mass, env.com_offset)
        return mass


@dataclass(frozen=True)
class ComDisplacementParams(RandomisationParams):
    mode: Mode = "startup"
    range: tuple[float, float] = (-0.1, 0.1)
    """Displacement of the trunk's centre of mass per axis [m]."""
    nominal: float | None = 0.0


@RANDOMISATION_TERMS.register("com_displacement")
class ComDisplacement(RandomisationTerm):
    """Displacement of the trunk (with payload) centre of mass, per axis [m]."""

    Params = ComDisplacementParams
    shape = (3,)

    def __call__(self, env: A1ThermalEnv, env_mask: torch.Tensor) -> torch.Tensor:
        offset = self.sample(env.num_envs, env.device)
        assign_rows(env.com_offset, env_mask, offset)
        env.sim.set_payload(env_mask, env.payload_mass, env.com_offset)
        return offset


@dataclass(frozen=True)
class ExternalForceParams(RandomisationParams):
    range: tuple[float, float] = (-30.0, 30.0)
    """Persistent force on the trunk per world axis [N]."""
    nominal: float | None = 0.0


@RANDOMISATION_TERMS.register("external_force")
class ExternalForce(RandomisationTerm):
    """A persistent external force on the trunk, per world axis [N]; the critic observes it."""

    Params = ExternalForceParams
    shape = (3,)

    def __call__(self, env: A1ThermalEnv, env_mask: torch.Tensor) -> torch.Tensor:
        force = self.sample(env.num_envs, env.device)
        assign_rows(env.external_force, env_mask, force)
        env.sim.set_external_force(env_mask, force)
        return force


@dataclass(frozen=True)
class GroundFrictionParams(RandomisationParams):
    mode: Mode = "startup"
    range: tuple[float, float] = (0.2, 1.25)
    """Friction coefficient of the robot-ground contact [-]."""
    nominal: float | None = 1.0


@RANDOMISATION_TERMS.register("ground_friction")
class GroundFriction(SimSetterTerm):
    """Ground friction coefficient [-], set on the robot's contact shapes (the ground is shared)."""

    Params = GroundFrictionParams
    setter = "set_friction"


@dataclass(frozen=True)
class InitialJointPositionsParams(RandomisationParams):
    range: tuple[float, float] = (0.5, 1.5)
    """Scale of the nominal (default) joint positions at reset [-]."""
    nominal: float | None = 1.0


@RANDOMISATION_TERMS.register("initial_joint_positions")
class InitialJointPositions(RandomisationTerm):
    """Initial joint positions as a per-joint multiple of the nominal pose, clipped to the joint range."""

    Params = InitialJointPositionsParams
    shape = (12,)

    def __call__(self, env: A1ThermalEnv, env_mask: torch.Tensor) -> torch.Tensor:
        scale = self.sample(env.num_envs, env.device)
        assign_rows(env.reset_joint_pos, env_mask, env.sim.default_joint_pos * scale)
        return scale


@dataclass(frozen=True)
class SystemDelayParams(RandomisationParams):
    range: tuple[float, float] = (0.0, 3.0)
    """Delay of the joint targets [control steps]; sampled as whole steps."""
    nominal: float | None = 0.0


@RANDOMISATION_TERMS.register("system_delay")
class SystemDelay(RandomisationTerm):
    """Action delay of 0-3 control steps (0-60 ms)."""

    Params = SystemDelayParams

    def draw(self, n: int, device: torch.device) -> torch.Tensor:
        """``n`` whole numbers of steps in the current range."""
        lo, hi = self.current_range
        return torch.randint(round(lo), round(hi) + 1, (n,), generator=self.generator, device=device)

    def __call__(self, env: A1ThermalEnv, env_mask: torch.Tensor) -> torch.Tensor:
        steps = self.sample(env.num_envs, env.device)
        env.sim.set_action_delay(env_mask, steps)
        return steps.float()


@dataclass(frozen=True)
class MotorStrengthParams(RandomisationParams):
    range: tuple[float, float] = (0.8, 1.2)
    """Scale of every motor's torque [-]."""
    nominal: float | None = 1.0


@RANDOMISATION_TERMS.register("motor_strength")
class MotorStrength(SimSetterTerm):
    """Per-motor torque scale [-]."""

    Params = MotorStrengthParams
    shape = (12,)
    setter = "set_motor_strength"


# The actuator and joint terms below go beyond the paper's table 1: off in these defaults, switched on by
# the task files (which give their ranges and the reasons). The three joint terms edit the simulator's own
# per-DOF fields, which on Newton refresh the solver's model of every world at the next step (with a device
# sync), so they default to startup mode: each robot keeps its joints, and the N robots span the range.


@dataclass(frozen=True)
class JointFrictionParams(RandomisationParams):
    enabled: bool = False
    mode: Mode = "startup"
    range: tuple[float, float] = (0.0, 0.3)
    """Coulomb friction torque of each joint [N m]."""
    nominal: float | None = 0.0


@RANDOMISATION_TERMS.register("joint_friction")
class JointFriction(SimSetterTerm):
    """Coulomb (gearbox) friction of each joint [N m], MuJoCo's ``dof_frictionloss``; per joint."""

    Params = JointFrictionParams
    shape = (12,)
    setter = "set_joint_friction"


@dataclass(frozen=True)
class JointDampingParams(RandomisationParams):
    enabled: bool = False
    mode: Mode = "startup"
    range: tuple[float, float] = (0.0, 0.5)
    """Viscous damping of each joint [N m s/rad], in place of the MJCF's."""
    nominal: float | None = 0.01
    """The MJCF's passive joint damping [N m s/rad]."""


@RANDOMISATION_TERMS.register("joint_damping")
class JointDamping(SimSetterTerm):
    """Viscous damping of each joint [N m s/rad], MuJoCo's ``dof_damping``; per joint."""

    Params = JointDampingParams
    shape = (12,)
    setter = "set_joint_damping"


@dataclass(frozen=True)
class JointArmatureParams(RandomisationParams):
    enabled: bool = False
    mode: Mode = "startup"
    range: tuple[float, float] = (0.005, 0.02)
    """Armature (reflected rotor inertia) of each joint [kg m^2], in place of the MJCF's."""
    nominal: float | None = 0.01
    """The MJCF's armature [kg m^2] (docs/A1.md)."""


@RANDOMISATION_TERMS.register("joint_armature")
class JointArmature(SimSetterTerm):
    """Armature of each joint [kg m^2], MuJoCo's ``dof_armature``; per joint."""

    Params = JointArmatureParams
    shape = (12,)
    setter = "set_joint_armature"


@dataclass(frozen=True)
class PDGainScaleParams(RandomisationParams):
    enabled: bool = False
    range: tuple[float, float] = (0.8, 1.2)
    """Scale of the PD gains kp and kd of each joint [-], each drawn on its own."""
    nominal: float | None = 1.0


@RANDOMISATION_TERMS.register("pd_gain_scale")
class PDGainScale(RandomisationTerm):
    """Factors on the PD law's kp (row 0) and kd (row 1) of each joint [-]; a PD-kernel input, cheap to
    change, so reset mode by default."""

    Params = PDGainScaleParams
    shape = (2, 12)

    def __call__(self, env: A1ThermalEnv, env_mask: torch.Tensor) -> torch.Tensor:
        scale = self.sample(env.num_envs, env.device)
        env.sim.set_pd_gain_scale(env_mask, scale[:, 0], scale[:, 1])
        return scale


@dataclass(frozen=True)
class InitialMotorTemperatureParams(RandomisationParams):
    range: tuple[float, float] = (35.0, 70.0)
    """Initial motor temperatures [C]: T_max - 25 .. T_max + 10 for T_max 60 (the paper's table 1; its
    text says T_max - 35)."""


@RANDOMISATION_TERMS.register("initial_motor_temperature")
class InitialMotorTemperature(RandomisationTerm):
    """Initial temperature of every motor [C], each drawn independently."""

    Params = InitialMotorTemperatureParams
    shape = (12,)

    def __call__(self, env: A1ThermalEnv, env_mask: torch.Tensor) -> torch.Tensor:
        temperature = self.sample(env.num_envs, env.device)
        assign_rows(env.reset_motor_temperature, env_mask, temperature)
        return temperature


@dataclass(frozen=True)
class AmbientTemperatureParams(RandomisationParams):
    range: tuple[float, float] = (0.0, 35.0)
    """Ambient (environment node) temperature [C]."""


@RANDOMISATION_TERMS.register("ambient_temperature")
class AmbientTemperature(RandomisationTerm):
    """Ambient temperature [C]."""

    Params = AmbientTemperatureParams

    def __call__(self, env: A1ThermalEnv, env_mask: torch.Tensor) -> torch.Tensor:
        ambient = self.sample(env.num_envs, env.device)
        assign_rows(env.reset_ambient, env_mask, ambient)
        return ambient


class RandomisationManager:
    """Runs the enabled terms of a config table at startup, at reset and at their intervals.

    Reset-mode terms that write the reset state (initial joints, temperatures, ambient) run before the
    env applies that state, so the order of the table does not matter.
    """

    def __init__(
        self, table: Mapping[str, RandomisationParams], device: torch.device, seed: int, dt: float
    ) -> None:
        self.dt = dt
        self.terms = [
            RANDOMISATION_TERMS.get(name)(name, params, device, seed)
            for name, params in table.items()
            if params.enabled
        ]
        self.time_since_interval = {t.name: 0.0 for t in self.terms if t.params.mode == "interval"}
        self.last_samples: dict[str, torch.Tensor] = {}
        """Each term's latest samples (N, *shape), drawn for every env; only the masked envs took them."""
        self._means: dict[str, torch.Tensor] = {}
        self.scale = 1.0
        self.in_effect: dict[str, torch.Tensor] | None = None
        """Each term's samples in effect per env (N, *shape), kept only after :meth:`track` (a diagnostic's
        view, :mod:`legged_thermal.eval.runaways`; training does not pay for it)."""

    def track(self) -> None:
        """Keep :attr:`in_effect` from the next sampling on: a term's entry appears at its first run after
        this, for every env (the unmasked ones with that run's draw until they take one of their own)."""
        self.in_effect = {}

    def set_curriculum(self, scale: float) -> None:
        """Use the fraction ``scale`` (clipped to [0, 1]) of every term's range around its nominal value."""
        self.scale = min(max(scale, 0.0), 1.0)
        for term in self.terms:
            term.scale = self.scale

    def apply(self, mode: Mode, env: A1ThermalEnv, env_mask: torch.Tensor) -> None:
        """Run every term of ``mode`` for the envs in ``env_mask`` (N,) bool; ``startup`` also runs the
        interval-mode terms, so that they hold a sampled value from the start rather than the nominal one
        until their first interval."""
        due = [
            t
            for t in self.terms
            if t.params.mode == mode or (mode == "startup" and t.params.mode == "interval")
        ]
        self._run(due, env, env_mask)

    def step(self, env: A1ThermalEnv) -> None:
        """Advance the interval clocks by one control step and run the terms that are due."""
        due = []
        for term in self.terms:
            if term.name not in self.time_since_interval:
                continue
            self.time_since_interval[term.name] += self.dt
            if self.time_since_interval[term.name] >= term.params.interval_s:
                self.time_since_interval[term.name] = 0.0
                due.append(term)
        self._run(due, env, env.all_envs)

    def interval_due(self) -> bool:
        """Whether the next :meth:`step` runs an interval-mode term (the same sums as :meth:`step`'s)."""
        return any(
            self.time_since_interval[term.name] + self.dt >= term.params.interval_s
            for term in self.terms
            if term.name in self.time_since_interval
        )

    def stage(self, mode: Mode, num_envs: int, device: torch.device) -> None:
        """Draw the next call's samples of every term of ``mode`` now (:meth:`RandomisationTerm.stage`)."""
        for term in self.terms:
            if term.params.mode == mode:
                term.stage(num_envs, device)

    def unstage(self) -> None:
        """Let every term draw its samples in its calls again."""
        for term in self.terms:
            term.staged = None

    def _run(self, terms: list[RandomisationTerm], env: A1ThermalEnv, env_mask: torch.Tensor) -> None:
        """Run ``terms`` and keep the mean of what took effect, one reduction for all of them."""
        if not terms:
            return
        per_env = []
        for term in terms:
            samples = term(env, env_mask)
            self.last_samples[term.name] = samples
            if self.in_effect is not None:
                if term.name in self.in_effect:
                    assign_rows(self.in_effect[term.name], env_mask, samples)
                else:
                    self.in_effect[term.name] = samples.clone()
            per_env.append(samples.float().reshape(env.num_envs, -1).mean(dim=1))
        zero = torch.zeros((), device=env_mask.device)
        previous = torch.stack([self._means.get(term.name, zero) for term in terms])
        means = masked_mean(torch.stack(per_env, dim=1), env_mask, previous)
        self._means.update(zip([term.name for term in terms], means, strict=True))

    def log(self) -> dict[str, torch.Tensor]:
        """Mean of each term's latest samples that took effect, e.g. ``randomisation/payload_mass``: over
        the envs of its last call that selected any (a reset-mode term runs every step, for the envs
        reset in that step, if any)."""
        return {f"randomisation/{name}": mean for name, mean in self._means.items()}

    def table(self) -> str:
        """A printable table of the enabled terms: key, mode and range."""
        width = max((len(t.name) for t in self.terms), default=0)
        rows = [
            f"  {t.name:<{width}} {t.params.mode:<9} [{t.params.range[0]:g}, {t.params.range[1]:g}]"
            for t in self.terms
        ]
        return "randomisation terms (key, mode, range):\n" + "\n".join(rows)
