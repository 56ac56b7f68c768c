"""The thermal headroom of measured torques, against a direct run of the network (CPU, no simulator)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from legged_thermal.errors import InputError
from legged_thermal.eval.headroom import main as headroom_main
from legged_thermal.eval.headroom import torque_headroom
from legged_thermal.thermal import ThermalNetwork, load_thermal_params

SCENARIO = {"init_temp": 35.0, "ambient": 25.0, "t_protect": 60.0}


def walking_torques(params) -> dict[str, float]:
    """Front legs heavier than rear legs, calves heaviest (like the shipped baseline)."""
    base = {"hip": 6.0, "thigh": 5.5, "calf": 9.5}
    return {
        name: base[params.node_kinds[name]] * (1.0 if name.startswith(("FR", "FL")) else 0.6)
        for name in params.motor_names
    }


def first_minute_at_t_protect(params, tau: torch.Tensor) -> float | None:
    """Reference: step the network second by second under a constant torque until a motor is hot."""
    network = ThermalNetwork(params, 1, "cpu", dt=1.0, dtype=torch.float64)
    network.reset(torch.ones(1, dtype=torch.bool), torch.full((1, 12), 35.0), torch.full((1,), 25.0))
    for second in range(1, 30 * 60 + 1):
        temperature, _ = network.step(tau.view(1, -1).double(), torch.zeros(1, 12, dtype=torch.float64))
        if temperature.max() >= 60.0:
            return second / 60.0
    return None


def test_headroom_matches_the_network_and_orders_the_cases() -> None:
    params = load_thermal_params()
    torques = walking_torques(params)
    result = torque_headroom(params, torques, factors=(1.0, 0.8, 0.5), **SCENARIO)
    tau = torch.tensor([torques[name] for name in params.motor_names])
    front = torch.tensor([name.startswith(("FR", "FL")) for name in params.motor_names])
    for f in (1.0, 0.8, 0.5):
        expected_all = first_minute_at_t_protect(params, tau * f)
        expected_front = first_minute_at_t_protect(params, torch.where(front, tau * f, tau))
        for got, expected in ((result["all_motors"][f"{f:g}"], expected_all),
                              (result["front_legs"][f"{f:g}"], expected_front)):  # fmt: skip
            assert (got is None) == (expected is None), f
            if expected is not None:
                assert got == pytest.approx(expected, abs=1.0 / 60.0 + 1e-9), f
    assert result["all_motors"]["1"] is not None and result["all_motors"]["0.5"] is None
    assert result["all_motors"]["0.8"] is None or result["all_motors"]["0.8"] > result["all_motors"]["1"]


def test_a_missing_motor_is_named() -> None:
    params = load_thermal_params()
    torques = walking_torques(params)
    del torques["RL_calf"]
    with pytest.raises(KeyError, match="RL_calf"):
        torque_headroom(params, torques, **SCENARIO)


def test_cli_reads_an_endurance_result_and_rejects_a_truncated_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    params = load_thermal_params()
    result = {
        "torque_rms_Nm": walking_torques(params),
        "scenario": {"payload_kg": 3.0, "ambient_C": 25.0, "init_temp_C": 35.0},
        "t_protect_C": 60.0,
    }
    path = tmp_path / "endurance.json"
    path.write_text(json.dumps(result))
    assert headroom_main([str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["all_motors"] == torque_headroom(params, result["torque_rms_Nm"], **SCENARIO)["all_motors"]
    path.write_text(json.dumps(result)[:40])
    with pytest.raises(InputError, match=r"endurance\.json: expected an endurance result"):
        headroom_main([str(path)])
    path.write_text(json.dumps(result | {"torque_rms_Nm": dict.fromkeys(result["torque_rms_Nm"])}))
    with pytest.raises(InputError, match=r"torque_rms_Nm are null"):  # a run too short for statistics
        headroom_main([str(path)])
