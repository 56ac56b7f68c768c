"""The policy's observation frame o_t, declared once: its blocks in order, each with its size, scale, noise,
clip and quantum; and the temperature sensor's first-order lag.

Every side builds o_t from :data:`OBSERVATION_TABLE` with its own reader per block, keyed by the block's
name: the environment reads torch tensors from the simulator (:mod:`legged_thermal.envs.observations`),
the controller numpy arrays from the robot's state (:mod:`legged_thermal.deploy.observation`); the
environment's ``policy_spec()`` writes the table's layout, names, offsets and scales to ``policy.json``.
Per block and entry:

    raw = quantise(reading, quantum) + uniform noise (training only)
    o = clip((raw - offset) * scale)

A block's scale and offset are numbers or the names of fields of the task's ``env.observations``
(:class:`~legged_thermal.envs.config.ObservationConfig`), its noise and quantum the names of such fields,
which the environment resolves; :data:`DEFAULT_POSE` as an offset is the robot's default joint pose. A
controller reads offsets, scales and quanta from ``policy.json`` (what the policy was trained with), and
sizes and clips from here.

Light to import: no torch or numpy; :func:`quantise` and :class:`FirstOrderLag` work on either's arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, TypeVar

from legged_thermal.sim.robot import JOINT_NAMES

Value = str | float
"""A number, or the name of an ``env.observations`` field that holds it."""
DEFAULT_POSE = "default_joint_pos"
"""The offset of a block read relative to the robot's default joint pose [rad]."""
XYZ = ("x", "y", "z")
JOINTS = tuple(JOINT_NAMES)

Array = TypeVar("Array")


@dataclass(frozen=True)
class ObservationBlock:
    """One block of o_t: consecutive entries read together."""

    name: str
    """The block's name: the key of its readers, the prefix of its entries' names (``joint_pos/FR_hip``)."""
    entries: tuple[str, ...]
    """Its entries' names; their count is the block's size."""
    scale: Value | tuple[Value, ...] = 1.0
    """o = (raw - offset) * scale: one for the block, or one per entry."""
    offset: Value = 0.0
    """Subtracted before scaling, in physical units, or :data:`DEFAULT_POSE`."""
    noise: str | None = None
    """The ``env.observations`` field of the uniform noise amplitude, in physical units (training only)."""
    clip: float | None = None
    """Bound on the scaled entries: o in [-clip, clip]; None = unbounded."""
    quantum: str | None = None
    """The ``env.observations`` field of the sensor's resolution (the reading is rounded to it; 0 = off)."""
    quantum_key: str = ""
    """The ``policy.json`` key that carries the quantum to a controller (the field's name when empty)."""

    @property
    def size(self) -> int:
        return len(self.entries)

    @property
    def spec_quantum_key(self) -> str:
        return self.quantum_key or self.quantum or ""

    def per_entry(self, value: Value | tuple[Value, ...]) -> tuple[Value, ...]:
        """One value per entry of a block-wide or per-entry ``value``."""
        if isinstance(value, tuple):
            if len(value) != self.size:
                raise ValueError(
                    f"observation block {self.name!r}: {len(value)} values for {self.size} entries"
                )
            return value
        return (value,) * self.size


class ObservationTable:
    """The blocks of o_t in order; see the module docstring.

    Args:
        blocks: The blocks, in the frame's order.
    """

    def __init__(self, blocks: tuple[ObservationBlock, ...]) -> None:
        self.blocks = blocks

    def names(self) -> list[str]:
        return [block.name for block in self.blocks]

    def get(self, name: str) -> ObservationBlock | None:
        """The block named ``name``, or None."""
        return next((block for block in self.blocks if block.name == name), None)

    @property
    def frame_dim(self) -> int:
        """Entries of o_t (57 for the A1)."""
        return sum(block.size for block in self.blocks)

    def layout(self) -> list[dict[str, Any]]:
        """``policy.json``'s ``obs_layout``: the name and size of each block, in order."""
        return [{"name": block.name, "size": block.size} for block in self.blocks]

    def entry_names(self) -> list[str]:
        """``policy.json``'s ``obs_names``: ``block/entry`` of every entry of o_t, in order."""
        return [f"{block.name}/{entry}" for block in self.blocks for entry in block.entries]

    def clip_bounds(self, names: list[str]) -> list[float] | None:
        """Per-entry bound of the scaled entries of the blocks ``names``, in that order (inf: unbounded), or
        None when none of them clips."""
        blocks = [self.get(name) for name in names]
        if all(block.clip is None for block in blocks):
            return None
        return [math.inf if block.clip is None else block.clip for block in blocks for _ in block.entries]


OBSERVATION_TABLE = ObservationTable(
    (
        ObservationBlock(
            "command", ("vx", "vy", "yaw_rate"), ("lin_vel_scale", "lin_vel_scale", "ang_vel_scale")
        ),
        ObservationBlock("base_ang_vel", XYZ, "ang_vel_scale", noise="ang_vel_noise"),
        ObservationBlock("projected_gravity", XYZ, noise="gravity_noise"),
        ObservationBlock("joint_pos", JOINTS, "joint_pos_scale", DEFAULT_POSE, noise="joint_pos_noise"),
        ObservationBlock("joint_vel", JOINTS, "joint_vel_scale", noise="joint_vel_noise"),
        ObservationBlock(
            "motor_temperature",
            JOINTS,
            "temperature_scale",
            "temperature_offset",
            quantum="temperature_quantum",
            quantum_key="temperature_quantum_C",
        ),
        ObservationBlock("last_action", JOINTS),
    )
)
"""o_t of the A1: command [m/s, m/s, rad/s], base angular velocity [rad/s], projected gravity [-], joint
positions [rad], velocities [rad/s], reported motor temperatures [C], the previous action [-]."""


def quantise(values: Array, quantum: float) -> Array:
    """``values`` (a torch tensor or numpy array) rounded to multiples of ``quantum`` (half to even); 0 =
    unchanged."""
    if quantum > 0.0:
        return (values / quantum).round() * quantum
    return values


@dataclass(frozen=True)
class FirstOrderLag:
    """A sensor's first-order lag: each step ``reading += alpha (value - reading)``, alpha = 1 - exp(-dt/tau).

    The motor temperature sensor's, in the simulator and in the emulated robot alike.
    """

    time_constant_s: float
    """tau [s]; 0 = no lag."""
    dt: float
    """Time between updates [s]."""

    @property
    def alpha(self) -> float:
        return 1.0 if self.time_constant_s <= 0.0 else 1.0 - math.exp(-self.dt / self.time_constant_s)

    def update(self, reading: Any, value: Any) -> None:
        """Move ``reading`` (a torch tensor or numpy array, in place) towards ``value``."""
        reading += self.alpha * (value - reading)
