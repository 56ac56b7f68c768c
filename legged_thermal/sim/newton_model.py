"""The Newton model and MuJoCo-Warp solver behind :class:`legged_thermal.sim.newton.A1Sim`.

One world per robot (``ModelBuilder.replicate`` of the A1 MJCF), one ground shared by all worlds: the
plane z = 0, or the heightfield of :mod:`legged_thermal.sim.terrain` with a plane just below it for robots
that walk off its edge. Warp and Newton are imported by the functions, on first use.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from legged_thermal.sim.config import SimConfig
from legged_thermal.sim.robot import (
    FOOT_NAMES,
    THIGH_NAMES,
    TRUNK_CAPSULE,
    a1_mjcf_path,
    default_joint_pos,
)
from legged_thermal.sim.terrain import HeightfieldTerrain

CAPACITY_OVERFLOWS = ("NEFC", "NJMAX_NNZ", "BROADPHASE", "NARROWPHASE", "CCD", "HFIELD", "NVMAX")
"""MuJoCo-Warp ``OverflowType`` flags that mean dropped contacts or constraint rows (the convergence flags
ITERATIONS and LS_ITERATIONS are expected at a small iteration cap and are left out)."""


def build_model(
    cfg: SimConfig, num_envs: int, origins: np.ndarray, terrain: HeightfieldTerrain | None, device: Any
) -> Any:
    """The finalized ``newton.Model`` of ``num_envs`` A1 worlds on the ground, each at its spawn point.

    Args:
        cfg: Physics and terrain settings.
        num_envs: Number of worlds.
        origins: (num_envs, 3) spawn points [m], z the ground height there.
        terrain: The heightfield, or None for the plane.
        device: The Warp device.
    """
    import newton

    # Each replicated world takes the template's gravity (Newton 1.8), not the outer builder's.
    template = newton.ModelBuilder(gravity=(0.0, 0.0, cfg.gravity))
    newton.solvers.SolverMuJoCo.register_custom_attributes(template)
    # MuJoCo-style contacts: no detection envelope beyond touching (fewer, cheaper contacts).
    template.default_shape_cfg.gap = 0.0
    template.default_shape_cfg.margin = 0.0
    template.add_mjcf(str(a1_mjcf_path()), enable_self_collisions=False)
    if terrain is not None:
        _trunk_box_to_capsule(template)

    builder = newton.ModelBuilder(gravity=(0.0, 0.0, cfg.gravity))
    newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
    builder.replicate(template, num_envs)
    ground_cfg = newton.ModelBuilder.ShapeConfig(mu=cfg.ground_friction, gap=0.0, margin=0.0)
    if terrain is None:
        builder.add_ground_plane(cfg=ground_cfg)
    else:
        data, low, high = terrain.normalised()
        field = newton.Heightfield(
            data=data,
            nrow=data.shape[0],
            ncol=data.shape[1],
            hx=terrain.half_x,
            hy=terrain.half_y,
            min_z=low,
            max_z=high,
        )
        builder.add_shape_heightfield(heightfield=field, cfg=ground_cfg, label="terrain")
        builder.add_ground_plane(height=terrain.plane_height, cfg=ground_cfg)
    model = builder.finalize(device=device)
    # Start every world at its spawn point (the solver's reference configuration uses model.joint_q).
    joint_q = model.joint_q.numpy().reshape(num_envs, -1)
    joint_q[:, 0:3] = origins + np.array([0.0, 0.0, cfg.base_init_height], dtype=np.float32)
    joint_q[:, 7:19] = default_joint_pos().numpy()
    model.joint_q.assign(joint_q.reshape(-1))
    return model


def _trunk_box_to_capsule(template: Any) -> None:
    """Replace the trunk box collider by the capsule along x of ``robot.TRUNK_CAPSULE`` (heightfields only).

    MuJoCo-Warp 3.17's box-heightfield collision returns spurious deep contacts with downward normals
    (checked against MuJoCo C on the same scene: 13 of 64 random box poses touching noise ground, depths up
    to 0.24 m where MuJoCo C finds 0.02 m), which launch a fallen robot; capsule- and sphere-heightfield
    contacts are sound. MuJoCo-Warp 4.0.0 (on the index; Newton 1.8 pins ~=3.17) gives the same contacts
    on that scene. The plain-MuJoCo backend uses the same capsule, so that both collide alike.
    """
    import newton
    import warp as wp

    index = next(i for i, lbl in enumerate(template.shape_label) if lbl.split("/")[-1] == "trunk")
    radius, half_length = TRUNK_CAPSULE
    template.shape_type[index] = newton.GeoType.CAPSULE
    template.shape_scale[index] = wp.vec3(radius, half_length, 0.0)
    position = wp.transform_get_translation(template.shape_transform[index])
    z_to_x = wp.quat_from_axis_angle(wp.vec3(0.0, 1.0, 0.0), 0.5 * np.pi)
    template.shape_transform[index] = wp.transform(position, z_to_x)
    template.shape_collision_radius[index] = radius + half_length


def make_solver(model: Any, cfg: SimConfig) -> Any:
    """``SolverMuJoCo`` on MuJoCo-Warp with the project's options and ``cfg.contact_capacity``."""
    import newton

    nconmax, njmax = cfg.contact_capacity
    solver = newton.solvers.SolverMuJoCo(
        model,
        solver="newton",
        integrator="implicitfast",
        cone="pyramidal",
        iterations=cfg.solver_iterations,
        ls_iterations=cfg.ls_iterations,
        nconmax=nconmax,
        njmax=njmax,
        use_mujoco_contacts=True,
        kinematic_switchable_roots=False,  # no unused per-world weld constraints
    )
    # Convergence notices ("solver iterations limit reached") are expected at a small iteration cap;
    # keep the genuine capacity-overflow warnings.
    overflow = solver._mujoco_warp.OverflowType
    opt = solver.mjw_model.opt
    opt.warn_overflow = int(opt.warn_overflow) & ~int(overflow.ITERATIONS | overflow.LS_ITERATIONS)
    return solver


def capacity_overflow_mask(solver: Any) -> int:
    """The bits of :data:`CAPACITY_OVERFLOWS` in MuJoCo-Warp's per-world ``overflow`` bitmask."""
    overflow = solver._mujoco_warp.OverflowType
    mask = 0
    for name in CAPACITY_OVERFLOWS:
        mask |= int(getattr(overflow, name))
    return mask


def contact_slots(model: Any, solver: Any, shapes_per_world: int) -> tuple[np.ndarray, list[int]]:
    """Force rows of the MuJoCo geoms (0-3 feet, 4 trunk, 5-8 thighs, -1 none) and the robot colliders.

    Returns:
        (ngeom,) int32 slot of each MuJoCo geom, and the indices (within a world) of the collider shapes.
    """
    labels = [lbl.split("/")[-1] for lbl in model.shape_label[:shapes_per_world]]
    slot_of_name = {name: i for i, name in enumerate(FOOT_NAMES)} | {"trunk": 4}
    slot_of_name |= {name: 5 + i for i, name in enumerate(THIGH_NAMES)}
    missing = set(slot_of_name) - set(labels)
    assert not missing, f"colliders missing from the A1 model: {missing}"
    geom_to_shape = solver.mjc_geom_to_newton_shape.numpy()[0]
    geom_slot = np.full(len(geom_to_shape), -1, dtype=np.int32)
    for geom, shape in enumerate(geom_to_shape):
        if 0 <= shape < shapes_per_world:
            geom_slot[geom] = slot_of_name.get(labels[shape], -1)
    return geom_slot, [labels.index(name) for name in slot_of_name]
