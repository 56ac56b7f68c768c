"""The A1 simulator layer: one interface, two backends, and the robot's facts.

- :mod:`~legged_thermal.sim.backend`: ``SimBackend``, the interface the environment drives;
- :mod:`~legged_thermal.sim.newton`: ``A1Sim``, Newton ``SolverMuJoCo`` (MuJoCo-Warp) worlds with a Warp PD
  torque loop (CPU or CUDA), :mod:`~legged_thermal.sim.newton_model`, their model and solver,
  :mod:`~legged_thermal.sim.newton_hooks`, their randomisation hooks, :mod:`~legged_thermal.sim.joint_params`,
  their joints' friction, damping, armature and PD gain scales, and :mod:`~legged_thermal.sim.kernels`,
  their Warp kernels;
- :mod:`~legged_thermal.sim.mujoco`: ``MujocoA1Sim``, plain MuJoCo on the CPU, and
  :mod:`~legged_thermal.sim.mujoco_model`, its robot's model;
- :mod:`~legged_thermal.sim.terrain`: the spawn points and the paper's periodic heightfield, which both
  backends build alike from ``SimConfig`` (plane or heightfield);
- :mod:`~legged_thermal.sim.robot`: joint, foot and body names, joint ranges, the MJCF, the default and
  lying poses;
- :mod:`~legged_thermal.sim.observation`: the observation table (o_t's blocks, scales, noise, quanta) and
  the temperature sensor's lag, shared by the environment and the controller;
- :mod:`~legged_thermal.sim.rotations`, :mod:`~legged_thermal.sim.contacts`,
  :mod:`~legged_thermal.sim.config` (``SimConfig``).

The package is light to import; ``A1Sim`` (Warp, Newton) and ``MujocoA1Sim`` (MuJoCo) load on first access.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from legged_thermal.lazy import lazy_exports
from legged_thermal.sim.config import SimConfig

if TYPE_CHECKING:
    from legged_thermal.sim.backend import SimBackend
    from legged_thermal.sim.mujoco import MujocoA1Sim
    from legged_thermal.sim.newton import A1Sim

__all__ = ["BACKENDS", "A1Sim", "MujocoA1Sim", "SimConfig", "default_backend", "make_sim"]

BACKENDS = ("newton", "mujoco")
"""The simulator backends :func:`make_sim` builds."""


def default_backend(device: str) -> str:
    """The simulator for ``device`` when none is named: plain MuJoCo on the CPU (about five times Newton's
    CPU speed for a few robots), Newton elsewhere."""
    return "mujoco" if device.startswith("cpu") else "newton"


def make_sim(backend: str, cfg: SimConfig, num_envs: int, device: str, *, seed: int) -> SimBackend:
    """The simulator of ``backend``: ``newton`` (Warp, CPU or CUDA) or ``mujoco`` (plain MuJoCo, CPU only).

    Args:
        backend: One of :data:`BACKENDS`.
        cfg: Physics, control and terrain settings.
        num_envs: Number of robots.
        device: ``"cpu"``, ``"cuda"`` or ``"cuda:N"`` (``mujoco``: ``"cpu"`` only).
        seed: Seed of the terrain generator.

    Raises:
        ValueError: An unknown backend, the mujoco backend on a non-CPU device, or the newton backend with
            a robot model other than the project's (``cfg.robot``).
    """
    import torch

    if backend == "newton":
        if cfg.robot != "a1":
            raise ValueError(
                f"the newton backend simulates the project's A1 only, got sim.robot={cfg.robot!r}; "
                "use --backend mujoco"
            )
        from legged_thermal.sim.newton import A1Sim

        return A1Sim(cfg, num_envs, device, seed=seed)
    if backend == "mujoco":
        from legged_thermal.sim.mujoco import MujocoA1Sim

        if torch.device(device).type != "cpu":
            raise ValueError(
                f"the mujoco backend runs on the CPU only, got device '{device}'; use --device cpu"
            )
        return MujocoA1Sim(cfg, num_envs, "cpu", seed=seed)
    raise ValueError(f"unknown backend '{backend}'; expected one of {', '.join(BACKENDS)}")


__getattr__ = lazy_exports(__name__, {"A1Sim": "newton", "MujocoA1Sim": "mujoco"})
