"""play and the endurance evaluation end to end on a policy exported by a tiny training run (CPU)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from legged_thermal.eval.endurance import main as endurance_main
from legged_thermal.telemetry import read_mcap

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def exported_policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A policy from a 1-iteration, 8-env training run of a1_thermal."""
    from legged_thermal.config import build
    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.envs.tasks import TASKS
    from legged_thermal.learning.runner import train

    run_dir = tmp_path_factory.mktemp("run")
    overrides = [
        "env.num_envs=8",
        "train.runner.max_iterations=1",
        "train.runner.num_steps_per_env=4",
        'train.runner.console="quiet"',
    ]
    cfg = build(TaskConfig, TASKS.get("a1_thermal").files(), overrides)
    env = A1ThermalEnv(cfg, device="cpu", backend="mujoco")
    result = train(env, cfg.train, run_dir, export_spec=env.policy_spec())
    return result.policy


def last_json(capsys: pytest.CaptureFixture[str]) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_endurance_reports_every_key(exported_policy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    endurance_main(
        ["--policy", str(exported_policy), "--minutes", "0.1", "--num-envs", "2", "--device", "cpu", "--json"]
    )
    result = last_json(capsys)
    for key in (
        "minutes_to_protection",
        "hottest_motor",
        "max_temperature_C",
        "vx_error_mean",
        "falls",
        "torque_rms_Nm",
        "base_height_mean_m",
        "pitch_mean_rad",
    ):
        assert key in result, key
    assert len(result["max_temperature_C"]) == 12 and len(result["torque_rms_Nm"]) == 12
    assert result["minutes_to_protection"] is None and result["tripped"] == 0  # 6 s from 35 C


def test_protection_ends_the_run(exported_policy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Motors that start above the protection threshold stop every robot at the first step."""
    endurance_main(
        [
            "--policy",
            str(exported_policy),
            "--minutes",
            "1",
            "--num-envs",
            "2",
            "--device",
            "cpu",
            "--init-temp",
            "61",
            "--json",
        ]
    )
    result = last_json(capsys)
    assert result["tripped"] == 2
    assert result["minutes_to_protection"] == pytest.approx(0.02 / 60.0, abs=1e-3)
    assert result["walking_minutes_mean"] == 0.0


def test_play_writes_mcap_and_plots(exported_policy: Path, tmp_path: Path) -> None:
    mcap = tmp_path / "play.mcap"
    result = subprocess.run(
        [
            sys.executable,
            "play.py",
            "--policy",
            str(exported_policy),
            "--seconds",
            "1",
            "--device",
            "cpu",
            "--backend",
            "mujoco",
            "--mcap",
            str(mcap),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    messages = read_mcap(mcap)
    steps = round(1.0 / 0.02)
    for channel in (
        "joint_states",
        "motor_temperature",
        "base",
        "command",
        "foot_contact",
        "reward_terms",
        "overheat",
    ):
        assert len(messages[f"/env0/{channel}"]) == steps, channel
    assert len(messages["/tf"]) == steps
    t, first = messages["/env0/joint_states"][0]
    assert t == pytest.approx(0.02) and len(first["position"]) == 12
    plots = sorted(p.name for p in (tmp_path / "play").glob("*.png"))
    assert "fig5_motor_temperature.png" in plots, result.stdout


def test_missing_policy_json_is_a_clear_error(exported_policy: Path, tmp_path: Path) -> None:
    lonely = tmp_path / "policy.pt"
    lonely.write_bytes(exported_policy.read_bytes())
    with pytest.raises(FileNotFoundError, match=r"no policy\.json beside it"):
        endurance_main(["--policy", str(lonely), "--minutes", "0.01", "--device", "cpu"])
