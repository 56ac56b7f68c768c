"""Configuration of the A1 simulator (physics, PD control, terrain, solver capacities)."""

from __future__ import annotations

from dataclasses import dataclass

from legged_thermal.config import check_fields
from legged_thermal.sim.robot import ROBOT_MODELS

FAST_TRUNK_MPS = 3.0
"""A trunk faster than this is not walking [m/s]: 2.5 times the fastest command, under the runaway bound
(:attr:`SimConfig.runaway_lin_speed`). Training logs how many robots pass it per step, and
``eval.runaways`` finds them; a robot falling under a strong push may (docs/RESULTS.md, "Robots that run
away")."""

PLANE_CAPACITY = (24, 128)
"""(nconmax, njmax) per world on the plane: 4 feet (1 contact each), the trunk box (<= 8) and 4 thigh
capsules (<= 2 each); 24 pyramidal contacts x 4 rows and the joint-limit rows."""
HFIELD_CAPACITY = (32, 160)
"""(nconmax, njmax) per world on the heightfield, from a measurement: 16 robots (Newton on the CPU,
MuJoCo-Warp 3.17), 1600 physics substeps of random joint targets (held 4 substeps, up to +-1 rad from the
standing pose), dropped every 2 s, half upright and half in random orientations so that trunks and thighs
hit the ground: at most 10 contacts (mean 2.3) and 40 constraint rows in a world. MuJoCo-Warp keeps at
most 4 contacts per heightfield pair, so the 9 colliders can reach 36. The capacity: 32 contacts (3x the
most measured) and 160 rows (32 pyramidal contacts x 4, 12 joint-limit and 12 joint friction-loss rows).
Contacts share one pool of nconmax x N; rows are per world. An overflow sets ``contact_overflow``."""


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
    """Heightfield only: margin of the periodic tile beyond the outermost spawn points [m]; the ground goes
    on ``terrain.WRAP_MARGIN`` further, and a flat plane lies beyond it."""

    terrain_wrap: bool = False
    """Heightfield only: move a robot whose trunk leaves the periodic tile back by whole periods (positions
    only: velocities, joints and contacts as they were), so that it walks on the terrain for as long as it
    likes (the evaluation's rough ground, and a1_thermal's training on its compact grid); without it a
    robot that walks past the border goes on on the plane beyond. Ignored on the plane (:attr:`wraps`), as
    the other heightfield settings are."""

    env_spacing: float = 2.0
    """Distance between neighbouring spawn points of the centred spawn grid [m]. Worlds do not collide with
    each other. On MuJoCo-Warp's heightfield keep the grid small (a1_thermal trains at 0.25 m with the
    wrap): its collisions run in float32 in the field's frame, and robots tens of metres from the centre
    blow up (docs/RESULTS.md, "Robots that run away")."""

    base_init_height: float = 0.35
    """Default spawn height of the trunk frame above the terrain at the spawn point [m]."""

    solver_iterations: int = 4
    """MuJoCo(-Warp) Newton-solver iterations per physics step."""

    ls_iterations: int = 8
    """MuJoCo(-Warp) line-search iterations per solver iteration."""

    nconmax: int = 0
    """MuJoCo-Warp contact capacity per world; 0: the need of the terrain (:attr:`contact_capacity`)."""

    njmax: int = 0
    """MuJoCo-Warp constraint rows per world; 0: the need of the terrain (:attr:`contact_capacity`)."""

    use_cuda_graph: bool = True
    """Capture the whole control step (all substeps) as one CUDA graph on CUDA devices."""

    runaway_lin_speed: float = 6.0
    """Trunk speed [m/s] above which a robot counts as diverged and is put back like a non-finite one
    (:mod:`legged_thermal.sim.nonfinite`): over twice a fall's 2.6 m/s from the spawn height, five times
    the fastest command. Training runs saw finite blow-ups at tens of m/s (docs/RESULTS.md, "Robots that run
    away")."""

    runaway_ang_speed: float = 100.0
    """Trunk or joint angular speed [rad/s] above which a robot counts as diverged (as above): about five
    times the motor's 21 rad/s."""

    robot: str = "a1"
    """The robot's description (:data:`legged_thermal.sim.robot.ROBOT_MODELS`): ``"a1"``, the project's, or
    ``"a1_menagerie"``, MuJoCo Menagerie's (plain-MuJoCo backend only; its own contact options and passive
    joint model, see :func:`legged_thermal.sim.mujoco_model.build_model`)."""

    gravity: float = -9.81
    """Gravity along world z [m/s^2]."""

    ground_friction: float = 0.01
    """Friction coefficient of the ground geom [-]. Robot colliders have MuJoCo priority 1, so their own
    friction (the value set by :meth:`A1Sim.set_friction`) is the one in effect; this low value only
    makes sure that the max-combination rule would give the same result without priorities."""

    @property
    def wraps(self) -> bool:
        """Whether robots are moved back by whole tiles: :attr:`terrain_wrap` on the heightfield."""
        return self.terrain_wrap and self.terrain == "heightfield"

    def __post_init__(self) -> None:
        if self.terrain not in ("plane", "heightfield"):
            raise ValueError(f"SimConfig.terrain must be 'plane' or 'heightfield', got {self.terrain!r}")
        if self.robot not in ROBOT_MODELS:
            raise ValueError(f"SimConfig.robot must be one of {', '.join(ROBOT_MODELS)}, got {self.robot!r}")
        check_fields(
            self,
            positive=(
                "sim_dt", "decimation", "torque_limit", "base_init_height", "env_spacing", "hfield_cell_size",
                "solver_iterations", "ls_iterations", "runaway_lin_speed", "runaway_ang_speed",
            ),
            non_negative=("kp", "kd", "height_noise", "max_slope", "hfield_border", "nconmax", "njmax"),
        )  # fmt: skip

    @property
    def contact_capacity(self) -> tuple[int, int]:
        """(nconmax, njmax) per world in effect: the values set, or else the terrain's need
        (:data:`PLANE_CAPACITY`, :data:`HFIELD_CAPACITY`)."""
        nconmax, njmax = PLANE_CAPACITY if self.terrain == "plane" else HFIELD_CAPACITY
        return self.nconmax or nconmax, self.njmax or njmax

    @property
    def control_dt(self) -> float:
        """Control (policy) step [s]: ``sim_dt * decimation``."""
        return self.sim_dt * self.decimation
