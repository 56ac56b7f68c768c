"""The A1 simulator: Newton SolverMuJoCo (MuJoCo-Warp) worlds with a Warp PD torque loop.

``SimConfig`` is light to import; ``A1Sim`` pulls in Warp and Newton on first access.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from legged_thermal.lazy import lazy_exports
from legged_thermal.sim.config import SimConfig

if TYPE_CHECKING:
    from legged_thermal.sim.a1_sim import A1Sim

__all__ = ["A1Sim", "SimConfig"]


__getattr__ = lazy_exports(__name__, {"A1Sim": "a1_sim"})
