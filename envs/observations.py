"""The environment's side of the observation table (:mod:`legged_thermal.sim.observation`): a torch reader
per block, from the simulator and the env's state, and the frame o_t built from them.

Light to import: torch, and the environment only for type checking.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import torch

from legged_thermal.sim.observation import DEFAULT_POSE, OBSERVATION_TABLE, ObservationTable, Value, quantise

if TYPE_CHECKING:
    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.envs.config import ObservationConfig

SIM_READERS: dict[str, Callable[[A1ThermalEnv], torch.Tensor]] = {
    "command": lambda env: env.commands,
    "base_ang_vel": lambda env: env.sim.base_ang_vel_b,
    "projected_gravity": lambda env: env.sim.projected_gravity_b,
    "joint_pos": lambda env: env.sim.joint_pos,
    "joint_vel": lambda env: env.sim.joint_vel,
    "motor_temperature": lambda env: env.reported_temperature,
    "last_action": lambda env: env.actions,
}
"""Each block's raw reading (N, size) in physical units, before the table's quantum and noise."""


class FrameBuilder:
    """o_t (N, frame_dim) of an env from the table's blocks and :data:`SIM_READERS`.

    Args:
        cfg: The task's ``env.observations``.
        default_joint_pos: (joints,) the robot's default pose [rad] (:data:`DEFAULT_POSE` offsets).
        device: Where the frame lives.
        table: The blocks of o_t.

    Raises:
        KeyError: A block of the table has no reader.
    """

    def __init__(
        self,
        cfg: ObservationConfig,
        default_joint_pos: torch.Tensor,
        device: str | torch.device,
        table: ObservationTable = OBSERVATION_TABLE,
    ) -> None:
        missing = [name for name in table.names() if name not in SIM_READERS]
        if missing:
            raise KeyError(f"observation blocks {missing} have no simulator reader in SIM_READERS")
        self.cfg, self.table, self.device = cfg, table, device
        self.blocks = table.blocks
        self._pose = default_joint_pos.tolist()
        self._readers = [SIM_READERS[block.name] for block in self.blocks]
        self._quanta = [float(getattr(cfg, block.quantum)) if block.quantum else 0.0 for block in self.blocks]
        self.offset = self._per_entry([block.offset for block in self.blocks])
        """(frame_dim,) subtracted before scaling: obs = (raw - offset) * scale."""
        self.scale = self._per_entry([block.scale for block in self.blocks])
        """(frame_dim,) per-entry scale."""
        noise = [block.noise if cfg.noise and block.noise else 0.0 for block in self.blocks]
        self.noise = self._per_entry(noise)
        """(frame_dim,) uniform noise amplitude, in physical units."""
        bound = table.clip_bounds(table.names())
        self._clip = None if bound is None else torch.tensor(bound, device=device)

    def _value(self, value: Value) -> float | list[float]:
        if value == DEFAULT_POSE:
            return self._pose
        return float(getattr(self.cfg, value)) if isinstance(value, str) else value

    def _per_entry(self, values: list) -> torch.Tensor:
        """A (frame_dim,) tensor from one value per block (a number, a field name or one per entry)."""
        parts = []
        for block, value in zip(self.blocks, values, strict=True):
            entries = [self._value(v) for v in value] if isinstance(value, tuple) else self._value(value)
            if isinstance(entries, list):
                parts.append(torch.tensor(entries))
            else:
                parts.append(torch.full((block.size,), entries))
        return torch.cat(parts).float().to(self.device)

    @property
    def frame_dim(self) -> int:
        return int(self.offset.shape[0])

    def quantum(self, name: str) -> float:
        """The resolution of block ``name``'s reading (0: none)."""
        return self._quanta[self.table.names().index(name)]

    def __call__(self, env: A1ThermalEnv, generator: torch.Generator) -> torch.Tensor:
        """o_t (N, frame_dim) of ``env``'s current state, scaled, with noise drawn from ``generator``."""
        readings = [quantise(read(env), q) for read, q in zip(self._readers, self._quanta, strict=True)]
        raw = torch.cat(readings, dim=1)
        u = torch.rand(raw.shape, generator=generator, device=self.device)
        raw = raw + (2.0 * u - 1.0) * self.noise
        frame = (raw - self.offset) * self.scale
        if self._clip is not None:
            frame = torch.clamp(frame, -self._clip, self._clip)
        return frame
