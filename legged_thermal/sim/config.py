"""Configuration of the A1 simulator (physics, PD control, terrain, solver capacities)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SimConfig:
    """Physics and low-level control settings shared by every world of an :class:`A1Sim`."""

    sim_dt: float = 0.005
    """Physics step [s]."""

    decimation: int = 4
    """Physics substeps per control step (0.005 s x 4 = 50 Hz policy)."""

    kp: float = 20.0
    """PD position gain [Nm/rad]."""

    kd: float = 0.5
    """PD velocity gain [Nms/rad]."""

    torque_limit: float = 33.5
    """Symmetric clip of every joint torque [Nm] (A1 motor peak torque)."""

    terrain: str = "plane"
    """Ground: ``"plane"`` (flat; tests, evaluation) or ``"heightfield"`` (the paper's training terrain)."""

    height_noise: float = 0.02
    """Heightfield only: amplitude of the uniform per-vertex height noise, +- this value [m]."""

    max_slope: float = 0.02
    """Heightfield only: largest gradient of the smooth large-scale undulation [-] (0.02 = 2 %)."""

    hfield_cell_size: float = 0.1
    """Heightfield only: horizontal distance between height samples [m]."""

    hfield_border: float = 10.0
    """Heightfield only: terrain margin beyond the outermost spawn points [m]; a flat plane lies beyond."""

    env_spacing: float = 2.0
    """Distance between neighbouring spawn points of the centred spawn grid [m]."""

    base_init_height: float = 0.35
    """Default spawn height of the trunk frame above the terrain at the spawn point [m]."""

    solver_iterations: int = 4
    """MuJoCo(-Warp) Newton-solver iterations per physics step."""

    ls_iterations: int = 8
    """MuJoCo(-Warp) line-search iterations per solver iteration."""

    nconmax: int = 24
    """Contacts per world on a plane: 4 feet (1 each) + trunk box (<= 8) + 4 thigh capsules (<= 2 each)."""

    njmax: int = 128
    """Constraint-row capacity per world: 24 pyramidal contacts x 4 rows + joint-limit rows."""

    use_cuda_graph: bool = True
    """Capture the whole control step (all substeps) as one CUDA graph on CUDA devices."""

    gravity: float = -9.81
    """Gravity along world z [m/s^2]."""

    ground_friction: float = 0.01
    """Friction coefficient of the ground geom [-]. Robot colliders have MuJoCo priority 1, so their own
    friction (the value set by :meth:`A1Sim.set_friction`) is the one in effect; this low value only
    makes sure that the max-combination rule would give the same result without priorities."""

    def __post_init__(self) -> None:
        if self.terrain not in ("plane", "heightfield"):
            raise ValueError(f"SimConfig.terrain must be 'plane' or 'heightfield', got {self.terrain!r}")
        if self.decimation < 1:
            raise ValueError(f"SimConfig.decimation must be >= 1, got {self.decimation}")

    @property
    def control_dt(self) -> float:
        """Control (policy) step [s]: ``sim_dt * decimation``."""
        return self.sim_dt * self.decimation
