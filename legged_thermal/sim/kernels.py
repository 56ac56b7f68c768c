"""Warp kernels of the A1 simulator: PD torques with RMS accumulation, action delay, derived state.

Layout conventions (per world ``w``; 13 bodies, 19 coordinates, 18 DOFs per world):
``joint_q[w * 19 + 0:3]`` trunk position, ``[3:7]`` trunk quaternion (x, y, z, w), ``[7:19]`` joint angles;
``joint_qd[w * 18 + 0:3]`` trunk CoM velocity (world), ``[3:6]`` angular velocity (world),
``[6:18]`` joint speeds.
"""

from __future__ import annotations

import warp as wp
from mujoco_warp._src.support import contact_force_fn
from mujoco_warp._src.types import vec5

from legged_thermal.sim.robot import DELAY_SLOTS, NUM_FEET, NUM_JOINTS


@wp.kernel
def push_targets_kernel(
    targets_in: wp.array2d[wp.float32],
    history: wp.array3d[wp.float32],
):
    """Shift the target history by one control step and store the new targets at slot 0."""
    w, j = wp.tid()
    for k in range(DELAY_SLOTS - 1, 0, -1):
        history[k, w, j] = history[k - 1, w, j]
    history[0, w, j] = targets_in[w, j]


@wp.kernel
def pd_torque_kernel(
    joint_q: wp.array[wp.float32],
    joint_qd: wp.array[wp.float32],
    history: wp.array3d[wp.float32],
    delay: wp.array[wp.int32],
    strength: wp.array2d[wp.float32],
    kp_scale: wp.array2d[wp.float32],
    kd_scale: wp.array2d[wp.float32],
    kp: float,
    kd: float,
    torque_limit: float,
    substep: int,
    decimation: int,
    coords_per_world: int,
    dofs_per_world: int,
    # outputs
    joint_f: wp.array[wp.float32],
    tau_sq_sum: wp.array2d[wp.float32],
    joint_torque: wp.array2d[wp.float32],
    torque_rms: wp.array2d[wp.float32],
    # optional per-substep log (null arrays when disabled)
    log_q: wp.array3d[wp.float32],
    log_qd: wp.array3d[wp.float32],
    log_tau: wp.array3d[wp.float32],
):
    """tau = clip(strength * (kp * kp_scale * (q_target - q) - kd * kd_scale * qd), +-limit), written to
    the joint forces.

    Accumulates tau^2 over the substeps of a control step; at the last substep writes
    ``torque_rms = sqrt(sum / decimation)`` and ``joint_torque = tau``.
    """
    w, j = wp.tid()
    q = joint_q[w * coords_per_world + 7 + j]
    qd = joint_qd[w * dofs_per_world + 6 + j]
    target = history[delay[w], w, j]
    tau = strength[w, j] * (kp * kp_scale[w, j] * (target - q) - kd * kd_scale[w, j] * qd)
    tau = wp.clamp(tau, -torque_limit, torque_limit)
    joint_f[w * dofs_per_world + 6 + j] = tau
    acc = tau * tau
    if substep > 0:
        acc += tau_sq_sum[w, j]
    tau_sq_sum[w, j] = acc
    if substep == decimation - 1:
        torque_rms[w, j] = wp.sqrt(acc / float(decimation))
        joint_torque[w, j] = tau
    if log_tau:
        log_q[substep, w, j] = q
        log_qd[substep, w, j] = qd
        log_tau[substep, w, j] = tau


@wp.kernel
def derived_state_kernel(
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    body_com: wp.array[wp.vec3],
    bodies_per_world: int,
    foot_offset: wp.vec3,
    # outputs
    base_lin_vel_w: wp.array[wp.vec3],
    base_lin_vel_b: wp.array[wp.vec3],
    base_ang_vel_b: wp.array[wp.vec3],
    projected_gravity_b: wp.array[wp.vec3],
    foot_pos_w: wp.array2d[wp.vec3],
    foot_vel_w: wp.array2d[wp.vec3],
):
    """Base velocities in the base frame, gravity direction in the base frame, foot positions/velocities.

    Newton's body twists hold the CoM velocity; the base linear velocity reported here is the velocity
    of the trunk frame origin (the point ``base_pos`` tracks).
    """
    w = wp.tid()
    b0 = w * bodies_per_world
    x = body_q[b0]
    rot = wp.transform_get_rotation(x)
    v_com = wp.spatial_top(body_qd[b0])
    omega = wp.spatial_bottom(body_qd[b0])
    v_origin = v_com - wp.cross(omega, wp.quat_rotate(rot, body_com[b0]))
    base_lin_vel_w[w] = v_origin
    base_lin_vel_b[w] = wp.quat_rotate_inv(rot, v_origin)
    base_ang_vel_b[w] = wp.quat_rotate_inv(rot, omega)
    projected_gravity_b[w] = wp.quat_rotate_inv(rot, wp.vec3(0.0, 0.0, -1.0))
    for f in range(NUM_FEET):
        b = b0 + 3 * (f + 1)  # calf bodies: 3, 6, 9, 12
        xc = body_q[b]
        p_foot = wp.transform_point(xc, foot_offset)
        p_com = wp.transform_point(xc, body_com[b])
        twist = body_qd[b]
        foot_pos_w[w, f] = p_foot
        foot_vel_w[w, f] = wp.spatial_top(twist) + wp.cross(wp.spatial_bottom(twist), p_foot - p_com)


@wp.kernel
def ground_contact_force_kernel(
    opt_cone: int,
    contact_frame: wp.array[wp.mat33],
    contact_friction: wp.array[vec5],
    contact_dim: wp.array[int],
    contact_efc_address: wp.array2d[int],
    contact_adhesion: wp.array[float],
    contact_geom: wp.array[wp.vec2i],
    contact_worldid: wp.array[int],
    efc_force: wp.array2d[float],
    njmax: int,
    nacon: wp.array[int],
    geom_slot: wp.array[wp.int32],
    # output
    slot_force: wp.array2d[wp.vec3],
):
    """Sum the world-frame contact force on each monitored robot geom (feet, trunk, thighs) per world.

    MuJoCo's contact force acts on ``geom[1]`` along the frame (normal from geom[0] to geom[1]); the
    force on ``geom[0]`` is its negative.
    """
    cid = wp.tid()
    if cid >= nacon[0]:
        return
    geoms = contact_geom[cid]
    world = contact_worldid[cid]
    slot1 = -1
    slot0 = -1
    if geoms[1] >= 0:
        slot1 = geom_slot[geoms[1]]
    if geoms[0] >= 0:
        slot0 = geom_slot[geoms[0]]
    if slot0 < 0 and slot1 < 0:
        return
    f6 = contact_force_fn(
        opt_cone,
        contact_frame,
        contact_friction,
        contact_dim,
        contact_efc_address,
        contact_adhesion,
        efc_force,
        njmax,
        nacon,
        world,
        cid,
        True,
    )
    force = wp.spatial_top(f6)
    if slot1 >= 0:
        wp.atomic_add(slot_force, world, slot1, force)
    if slot0 >= 0:
        wp.atomic_add(slot_force, world, slot0, -force)


@wp.kernel
def collect_overflow_kernel(
    overflow: wp.array[int],
    capacity_mask: int,
    # output
    capacity_overflow: wp.array[wp.int32],
):
    """OR the capacity-overflow bits of this substep's MuJoCo-Warp bitmask into ``capacity_overflow``."""
    w = wp.tid()
    bits = overflow[w] & capacity_mask
    if bits != 0:
        capacity_overflow[w] = capacity_overflow[w] | bits


@wp.kernel
def wrap_positions_kernel(
    period: wp.vec2,
    coords_per_world: int,
    bodies_per_world: int,
    # in-out
    joint_q: wp.array[wp.float32],
    body_q: wp.array[wp.transform],
):
    """Move each world whose trunk has left the tile [-period / 2, period / 2] back by whole periods.

    Shifts the trunk position and every body pose in x and y; velocities and joint angles are untouched.
    """
    w = wp.tid()
    q0 = w * coords_per_world
    shift_x = -period[0] * wp.round(joint_q[q0] / period[0])
    shift_y = -period[1] * wp.round(joint_q[q0 + 1] / period[1])
    if shift_x == 0.0 and shift_y == 0.0:
        return
    joint_q[q0] = joint_q[q0] + shift_x
    joint_q[q0 + 1] = joint_q[q0 + 1] + shift_y
    shift = wp.vec3(shift_x, shift_y, 0.0)
    for b in range(w * bodies_per_world, (w + 1) * bodies_per_world):
        pose = body_q[b]
        body_q[b] = wp.transform(wp.transform_get_translation(pose) + shift, wp.transform_get_rotation(pose))


@wp.kernel
def put_back_nonfinite_kernel(
    nominal_q: wp.array2d[wp.float32],
    coords_per_world: int,
    dofs_per_world: int,
    max_lin_speed: float,
    max_ang_speed: float,
    # in-out
    joint_q: wp.array[wp.float32],
    joint_qd: wp.array[wp.float32],
    history: wp.array3d[wp.float32],
    tau_sq_sum: wp.array2d[wp.float32],
    joint_torque: wp.array2d[wp.float32],
    torque_rms: wp.array2d[wp.float32],
    # output
    nonfinite: wp.array[wp.bool],
):
    """Flag each world whose joint coordinates, speeds or RMS torques hold a NaN or an inf, or whose trunk
    speed exceeds ``max_lin_speed`` or an angular speed (trunk or joint) ``max_ang_speed`` (a blow-up that
    stayed finite), and give it the nominal state: ``nominal_q`` at rest, the target history at its joint
    angles, zero torques."""
    w = wp.tid()
    q0, d0 = w * coords_per_world, w * dofs_per_world
    bad = wp.int32(0)  # a dynamic variable: changed inside the loops
    for i in range(coords_per_world):
        if not wp.isfinite(joint_q[q0 + i]):
            bad = wp.int32(1)
    for i in range(dofs_per_world):
        qd = joint_qd[d0 + i]
        if not wp.isfinite(qd) or (i >= 3 and wp.abs(qd) > max_ang_speed):
            bad = wp.int32(1)
    v = wp.vec3(joint_qd[d0], joint_qd[d0 + 1], joint_qd[d0 + 2])
    if wp.length(v) > max_lin_speed:
        bad = wp.int32(1)
    for j in range(NUM_JOINTS):
        if not wp.isfinite(torque_rms[w, j]):
            bad = wp.int32(1)
    nonfinite[w] = bad != 0
    if bad == 0:
        return
    for i in range(coords_per_world):
        joint_q[q0 + i] = nominal_q[w, i]
    for i in range(dofs_per_world):
        joint_qd[d0 + i] = 0.0
    first_joint = coords_per_world - NUM_JOINTS
    for j in range(NUM_JOINTS):
        for k in range(DELAY_SLOTS):
            history[k, w, j] = nominal_q[w, first_joint + j]
        tau_sq_sum[w, j] = 0.0
        joint_torque[w, j] = 0.0
        torque_rms[w, j] = 0.0


@wp.kernel
def clear_flagged_forces_kernel(
    flagged: wp.array[wp.bool],
    # in-out
    slot_force: wp.array2d[wp.vec3],
):
    """Zero the contact-force rows (all slots) of the flagged worlds."""
    w, s = wp.tid()
    if flagged[w]:
        slot_force[w, s] = wp.vec3(0.0)
