"""play and the endurance evaluation end to end on a policy exported by a tiny training run (CPU)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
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
        "yaw_rate_mean",
        "yaw_rate_error_mean",
        "curve",
        "falls",
        "torque_rms_Nm",
        "base_height_mean_m",
        "pitch_mean_rad",
        "vx_first_5min",
        "vx_last_5min",
        "trace",
    ):
        assert key in result, key
    assert len(result["max_temperature_C"]) == 12 and len(result["torque_rms_Nm"]) == 12
    assert result["minutes_to_protection"] is None and result["tripped"] == 0  # 6 s from 35 C
    assert result["minutes_to_fall"] is None and result["falls"] == 0
    assert result["minutes_to_fall_per_env"] == [None, None]
    assert {"git_commit", "device_name", "date", "command"} <= result["run_info"].keys()
    assert result["scenario"]["terrain"] == "flat"
    assert result["vx_first_5min"] is None and result["vx_last_5min"] is None  # shorter than 5 minutes
    assert result["trace"]["walking"] == [2] * 6 and result["scenario"]["joule_scale"] == 1.0


def test_endurance_on_rough_ground(exported_policy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--terrain rough: the periodic heightfield with the wrap, recorded in the JSON."""
    from legged_thermal.scenario.config import Scenario, scenario_overrides

    overrides = scenario_overrides(Scenario(terrain="rough"))
    assert 'sim.terrain="heightfield"' in overrides and "sim.terrain_wrap=true" in overrides
    assert "sim.env_spacing=2.0" in overrides  # the evaluation's grid, not the training task's
    assert 'sim.terrain="plane"' in scenario_overrides(Scenario())
    with pytest.raises(ValueError, match=r"Scenario\.terrain must be one of flat, rough, got 'bumpy'"):
        Scenario(terrain="bumpy")
    argv = ["--policy", str(exported_policy), "--minutes", "0.05", "--num-envs", "2", "--device", "cpu"]
    endurance_main([*argv, "--terrain", "rough", "--json"])
    result = last_json(capsys)
    assert result["scenario"]["terrain"] == "rough" and result["backend"] == "mujoco"
    with pytest.raises(SystemExit) as error:
        endurance_main([*argv, "--terrain", "bumpy"])
    assert error.value.code == 2


@pytest.mark.parametrize("task", ["a1_thermal", "a1_baseline"])
def test_every_robot_gets_the_scenario_command(task: str) -> None:
    """No standing, turning-in-place or small-command draws of the training task reach the evaluation."""
    import torch

    from legged_thermal.config import build
    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.envs.tasks import TASKS
    from legged_thermal.scenario.config import Scenario, scenario_overrides

    scenario = Scenario(num_envs=64, command=(0.05, 0.02, 0.5))
    env = A1ThermalEnv(build(TaskConfig, TASKS.get(task).files(), scenario_overrides(scenario)), device="cpu")
    env._resample_commands(torch.ones(env.num_envs, dtype=torch.bool))
    assert torch.allclose(env.commands, torch.tensor([scenario.command] * env.num_envs))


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
    assert result["tripped"] == 2 and result["falls"] == 0 and result["minutes_to_fall"] is None
    assert result["minutes_to_protection"] == pytest.approx(0.02 / 60.0, abs=1e-3)
    assert result["walking_minutes_mean"] == 0.0
    # No robot walked a step: statistics without samples are null, never a made-up 0
    assert result["samples"] == 0 and result["nonfinite_resets"] == 0
    assert result["vx_mean"] is None and result["vx_error_mean"] is None and result["pitch_mean_rad"] is None
    assert set(result["torque_rms_Nm"].values()) == {None}


def test_play_writes_mcap_and_plots(exported_policy: Path, tmp_path: Path, read_scenes) -> None:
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
    assert_scene_follows_the_motors(mcap, messages, exported_policy, read_scenes)


def assert_scene_follows_the_motors(mcap: Path, messages: dict, policy: Path, read_scenes) -> None:
    """The play MCAP's 3D scene (foxglove.SceneUpdate, decoded with foxglove-sdk's schema) has an entity
    on every link frame of /tf, each motor's link coloured by that motor's temperature at that time."""
    from legged_thermal.telemetry.scene import temperature_rgb

    t_max = json.loads(policy.with_name("policy.json").read_text())["t_max_C"]
    links = {tf["child_frame_id"] for tf in messages["/tf"][0][1]["transforms"]} - {"env0/base"}
    temperature = {round(t / 0.02): m for t, m in messages["/env0/motor_temperature"]}
    scenes = read_scenes(mcap, "/env0/scene")
    assert len(scenes) == 10  # every 0.1 s of the 1 s
    colours = []
    for t, update in scenes:
        entities = {entity.id: entity for entity in update.entities}
        assert links <= set(entities) and len(links) == 13
        logged = temperature[round(t / 0.02)]
        expected = temperature_rgb(logged["temperature_C"], 25.0, t_max)  # play's ambient: 25 C
        colour = [entities[f"env0/{name}"].cylinders[0].color for name in logged["name"]]
        colours.append([(c.r, c.g, c.b) for c in colour])
        np.testing.assert_allclose(colours[-1], expected, atol=1e-9)
    assert colours[0] != colours[-1]  # the motors heat (or cool) and their colours follow
    assert len(read_scenes(mcap, "/terrain")) == 1


def test_missing_policy_json_is_a_clear_error(exported_policy: Path, tmp_path: Path) -> None:
    lonely = tmp_path / "policy.pt"
    lonely.write_bytes(exported_policy.read_bytes())
    with pytest.raises(FileNotFoundError, match=r"no policy\.json beside it"):
        endurance_main(["--policy", str(lonely), "--minutes", "0.01", "--device", "cpu"])


def test_thermal_scalings_give_the_scaled_network() -> None:
    """Scenario(joule_scale, capacitance_scale, ambient_resistance_scale): the env's network heats as one
    built from the parameter file with k, the motors' capacities and their resistances to ambient scaled."""
    import dataclasses

    import torch

    from legged_thermal.eval.scenario import make_env
    from legged_thermal.scenario.config import Scenario
    from legged_thermal.thermal import ThermalNetwork

    scenario = Scenario(
        num_envs=2, backend="mujoco", joule_scale=1.5, capacitance_scale=0.8, ambient_resistance_scale=1.2
    )
    env = make_env("a1_thermal", scenario, "cpu")
    params = env.thermal.params
    motors = set(params.motor_names)
    edges = tuple(
        dataclasses.replace(edge, resistance=edge.resistance * 1.2)
        if {edge.node_a, edge.node_b} & motors and params.boundary_name in (edge.node_a, edge.node_b)
        else edge
        for edge in params.edges
    )
    capacities = tuple(
        c * 0.8 if name in motors else c
        for name, c in zip(params.state_names, params.capacitances, strict=True)
    )
    scaled = ThermalNetwork(
        params.replace(joule_coeff=params.joule_coeff * 1.5, capacitances=capacities, edges=edges), 2, "cpu"
    )
    nominal = ThermalNetwork(params, 2, "cpu")
    tau = torch.full((2, 12), 8.0)
    for network in (env.thermal, scaled, nominal):
        network.reset(env.all_envs, torch.full((2,), 35.0), torch.full((2,), 25.0))
        for _ in range(3000):  # 1 minute
            network.step(tau, torch.zeros_like(tau))
    assert torch.allclose(env.thermal.temperature, scaled.temperature, atol=1e-3)
    assert (env.thermal.motor_temperature > nominal.motor_temperature + 1.0).all()  # it heats faster


def test_timeline_windows_and_trace() -> None:
    """The first and last 5 minutes' mean speed and the per-bin trace of a synthetic 400 s run."""
    import torch

    from legged_thermal.scenario.timeline import Timeline

    timeline = Timeline(20000, 0.02, "cpu")  # 400 s: the windows are steps [0, 15000) and [5000, 20000)
    assert timeline.bin_steps == 112  # ceil(20000 / 180)
    walking, counted = torch.tensor([True, False]), torch.tensor([1.0, 0.0], dtype=torch.float64)
    temperature = torch.tensor([[40.0, 45.0], [70.0, 70.0]])  # robot 1 has stopped: not the hottest
    for step in range(20000):
        vx = torch.full((2,), 1.0 if step < 10000 else 0.4, dtype=torch.float64)
        # robot 1 is not counted: its yaw rate must not show
        yaw_rate = torch.tensor([0.1 if step < 10000 else -0.2, 5.0], dtype=torch.float64)
        timeline.add_speed(step, counted, vx, yaw_rate)
        timeline.record(step, walking, temperature + step * 1e-3)
    summary = timeline.summary()
    assert summary["vx_first_5min"] == pytest.approx((10000 + 5000 * 0.4) / 15000)
    assert summary["vx_last_5min"] == pytest.approx((5000 + 10000 * 0.4) / 15000)
    trace = summary["trace"]
    assert len(trace["t_min"]) == 179 and trace["t_min"][-1] == pytest.approx(400.0 / 60.0, abs=1e-4)
    assert trace["vx_mean"][0] == 1.0 and trace["vx_mean"][-1] == pytest.approx(0.4)
    yaw = trace["yaw_rate_mean"]
    assert yaw[0] == pytest.approx(0.1) and yaw[-1] == pytest.approx(-0.2)
    assert trace["hottest_C"][0] == pytest.approx(45.0 + 111e-3, abs=0.01) and set(trace["walking"]) == {1}
    short = Timeline(100, 0.02, "cpu").summary()
    assert short["vx_first_5min"] is None and short["trace"]["vx_mean"] == [None, None]
    assert short["trace"]["yaw_rate_mean"] == [None, None]


def test_thermal_mismatch_runs_draws_and_replots(
    exported_policy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], exit_status
) -> None:
    from legged_thermal.eval.thermal_mismatch import main as mismatch_main

    figure = tmp_path / "mismatch.png"
    argv = ["--policy", str(exported_policy), "--minutes", "0.02", "--num-envs", "1", "--device", "cpu"]
    mismatch_main(
        [
            *argv,
            "--condition",
            "nominal",
            "--condition",
            "joule_scale=1.5,ambient=35",
            "--out",
            str(figure),
            "--json",
        ]
    )
    line = capsys.readouterr().out.strip().splitlines()[-1]
    rows = json.loads(line)["rows"]
    assert [row["condition"] for row in rows] == ["nominal", "joule_scale=1.5,ambient=35"]
    assert rows[1]["fields"] == {"joule_scale": 1.5, "ambient": 35.0}
    assert rows[1]["joule_coeff"] == pytest.approx(1.5 * rows[0]["joule_coeff"], rel=1e-5)
    assert figure.stat().st_size > 0 and len(rows[0]["trace"]["t_min"]) == 2  # 1.2 s in bins of 1 s
    saved = tmp_path / "rows.json"
    saved.write_text(line)
    replot = tmp_path / "replot.png"
    assert (
        exit_status(mismatch_main, ["--replot", str(saved), "--out", str(replot)]) == 0 and replot.is_file()
    )
    assert exit_status(mismatch_main, ["--replot", str(figure), "--out", str(replot)]) == 2
    other = tmp_path / "other.json"  # a second policy's run, joined into one figure
    other.write_text(json.dumps({"rows": [{**rows[0], "policy": "other"}]}))
    replot.unlink()
    both = ["--replot", str(saved), "--replot", str(other), "--out", str(replot)]
    assert exit_status(mismatch_main, both) == 0 and replot.is_file()
    missing = tmp_path / "none.json"
    assert exit_status(mismatch_main, [*both[:2], "--replot", str(missing), *both[4:]]) == 2
    assert f"--replot {missing}: expected a saved --json line" in capsys.readouterr().err
    assert exit_status(mismatch_main, [*argv, "--condition", "joule_scale=0"]) == 2
    assert exit_status(mismatch_main, [*argv, "--condition", "speed=2"]) == 2
    assert exit_status(endurance_main, [*argv[:2], "--joule-scale", "-1"]) == 2
    assert "--joule-scale: expected a number > 0, got '-1'" in capsys.readouterr().err


def test_trips_and_falls_are_counted_apart() -> None:
    """The median time to protection is over the robots that tripped: in a rough-ground run of the a1_thermal
    shipped until 2026-12-25 (9 tripped, 7 fell; its per-robot times below) it is the 5th of the 9 trips,
    8.016 min; a fallen robot is no trip."""
    from legged_thermal.scenario.tally import lower_median

    per_env = [None, None, 28.464, 7.715, 5.967, None, 12.017, 8.297, 19.363, None, None, 5.859, 5.992, 8.016]
    per_env += [None, None]  # git show 1bf1bf7:docs/results/a1_thermal-endurance-rough.json
    assert lower_median(per_env) == 8.016
    assert lower_median([3.0, None, 1.0, 2.0, 4.0]) == 2.0  # the lower middle of an even count
    assert lower_median([None, None]) is None and lower_median([]) is None
