"""Calibration of the Joule coefficient: the replay on a grid of coefficients and the interpolation."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import torch

from legged_thermal.eval.calibrate import (
    interpolate_coefficient,
    minutes_to_protection_grid,
    write_calibration,
)
from legged_thermal.thermal import load_thermal_params
from legged_thermal.thermal.params import default_params_path


def leg_torques(calf: float, steps: int = 5) -> torch.Tensor:
    """A constant trace (steps, 1, 12): thigh 0.6x and hip 0.3x of the calf torque, as the report uses."""
    per_leg = torch.tensor([0.3 * calf, 0.6 * calf, calf])
    return per_leg.repeat(4).expand(steps, 1, 12).clone()


def test_grid_replay_matches_the_thermal_report() -> None:
    """k = 0.4 at 10 Nm equals the report's minutes to T_max; a larger k equals a larger torque."""
    from legged_thermal.thermal.__main__ import build_report

    params = load_thermal_params()
    report = build_report()["minutes_to_tmax"]
    speed = torch.zeros(5, 1, 12)
    k0 = params.joule_coeff
    scaled_k = k0 * (12.0 / 10.0) ** 2  # 10 Nm at this coefficient heats like 12 Nm at k0
    minutes = minutes_to_protection_grid(
        params,
        leg_torques(10.0),
        speed,
        (k0, scaled_k),
        minutes=30.0,
        init_temp=35.0,
        ambient=25.0,
        t_protect=60.0,
        dt=0.02,
    )
    assert minutes[0, 0] == pytest.approx(report["10"], abs=0.02)
    assert minutes[1, 0] == pytest.approx(report["12"], abs=0.02)


def test_grid_replay_never_trips_at_low_torque() -> None:
    params = load_thermal_params()
    minutes = minutes_to_protection_grid(
        params,
        leg_torques(2.0),
        torch.zeros(5, 1, 12),
        (0.4,),
        minutes=5.0,
        init_temp=35.0,
        ambient=25.0,
        t_protect=60.0,
        dt=0.02,
    )
    assert math.isinf(minutes[0, 0])


def test_interpolation_is_log_linear_between_bracketing_values() -> None:
    grid = (0.2, 0.4, 0.8)
    median = np.array([np.inf, 10.0, 5.0])
    assert interpolate_coefficient(grid, median, 10.0) == pytest.approx(0.4)
    assert interpolate_coefficient(grid, median, 7.5) == pytest.approx(math.sqrt(0.4 * 0.8))
    assert interpolate_coefficient(grid, median, 2.0) is None  # not reached even at the largest k


def test_write_calibration_is_read_back(tmp_path: Path) -> None:
    path = tmp_path / "thermal.toml"
    path.write_text(default_params_path().read_text())
    write_calibration(path, 0.5321, "a test procedure")
    params = load_thermal_params(path)
    assert params.joule_coeff == pytest.approx(0.5321)
    written = tomllib.loads(path.read_text())
    original = tomllib.loads(default_params_path().read_text())
    assert written["calibration"]["status"] == "calibrated"
    assert written["calibration"]["procedure"] == "a test procedure"
    assert written["calibration"]["joule_coeff"] == pytest.approx(0.5321)
    # Only the [calibration] section changes, although the file's header comment names it too
    assert "[calibration]" in path.read_text().split("\n[meta]")[0]
    assert {k: v for k, v in written.items() if k != "calibration"} == {
        k: v for k, v in original.items() if k != "calibration"
    }
