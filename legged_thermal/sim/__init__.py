"""The A1 simulator: Newton SolverMuJoCo (MuJoCo-Warp) worlds with a Warp PD torque loop.

``SimConfig`` is light to import; ``A1Sim`` pulls in Warp and Newton on first access.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from legged_thermal.sim.config import SimConfig

if TYPE_CHECKING:
    from legged_thermal.sim.a1_sim import A1Sim

__all__ = ["A1Sim", "SimConfig"]


def __getattr__(name: str):
    if name == "A1Sim":
        from legged_thermal.sim.a1_sim import A1Sim

        return A1Sim
    raise AttributeError(f"module 'legged_thermal.sim' has no attribute {name!r}")
