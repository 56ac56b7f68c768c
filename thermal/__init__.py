"""Whole-body thermal model of the quadruped (paper section II) and its control barrier function.

- :mod:`.params`: :class:`ThermalParams`, the validated network, and the TOML loader.
- :mod:`.heat`: the heat law, each motor's heat from its torque and speed, and the constant heat.
- :mod:`.network`: :class:`ThermalNetwork`, the batched ZOH-discretised model used in the env.
- :mod:`.cbf`: the barrier of the thermal reward and gamma_T from eq. 8 (torch only).
- :mod:`.sysid`: least-squares identification of grouped parameters from traces.
- :mod:`.online`: the online estimate of each motor's Joule coefficient and the ambient, while walking.
- :mod:`.governor`: the run-time thermal governor that scales the command (torch only).

Names are loaded lazily, so importing the package (or ``--help`` of its CLI) does not import torch.
"""

from __future__ import annotations

from legged_thermal.lazy import lazy_exports

_EXPORTS = {
    "ThermalEdge": "params",
    "ThermalParams": "params",
    "ThermalParamsError": "params",
    "load_thermal_params": "params",
    "ThermalNetwork": "network",
    "state_space_matrices": "network",
    "discretize_zoh": "network",
    "CBFConfig": "cbf",
    "cbf_barrier": "cbf",
    "FitResult": "sysid",
    "fit_thermal_params": "sysid",
    "EstimatorConfig": "online",
    "OnlineThermalEstimator": "online",
    "GovernorConfig": "governor",
    "ThermalGovernor": "governor",
    "load_governor_config": "governor",
}

__all__ = sorted(_EXPORTS)


__getattr__ = lazy_exports(__name__, _EXPORTS)
