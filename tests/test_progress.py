"""The progress bar of the long commands (legged_thermal.progress): off unless stderr is a terminal, off with
--quiet, and the simulated time, speed, hottest motor and walking robots when on."""

from __future__ import annotations

import io
import time
from types import SimpleNamespace

import pytest
import torch

from legged_thermal.progress import SimProgress, hottest_motor


class Terminal(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def fake_env(temperature: list[list[float]]) -> SimpleNamespace:
    """What the bar reads of an env: motor temperatures (N, J) [C], joint names and trunk angular velocities
    (robot i turns at 0.1 * (i + 1) rad/s)."""
    names = [f"joint{j}" for j in range(len(temperature[0]))]
    n = len(temperature)
    omega = torch.zeros(n, 3)
    omega[:, 2] = 0.1 * torch.arange(1, n + 1)
    return SimpleNamespace(
        thermal=SimpleNamespace(motor_temperature=torch.tensor(temperature)),
        sim=SimpleNamespace(joint_names=names, base_ang_vel_b=omega),
        num_envs=len(temperature),
    )


ENV = fake_env([[30.0, 41.0, 35.0], [55.0, 20.0, 36.0]])


def test_hottest_motor_of_the_walking_robots() -> None:
    assert hottest_motor(ENV) == ("joint0", 55.0)  # robot 1's first motor
    assert hottest_motor(ENV, torch.tensor([True, False])) == ("joint1", 41.0)  # robot 0 alone
    assert hottest_motor(ENV, torch.tensor([False, False])) == ("joint0", 55.0)  # none walks: all


def run_bar(stream: io.StringIO, **kwargs) -> str:
    """Two runs of 30 s each through a bar of 60 s: updates, a redraw, the end; what the bar wrote."""
    with SimProgress(60.0, desc="endurance", file=stream, **kwargs) as bar:
        bar.begin("first", offset_s=0.0)
        bar.update(0.02, ENV, torch.tensor([True, True]))
        time.sleep(0.01)
        bar.finish(30.0, ENV, torch.tensor([True, True]))
        bar.begin("second", offset_s=30.0)
        bar.update(0.02, ENV, torch.tensor([True, False]))
        time.sleep(0.01)
        bar.finish(12.0, ENV, torch.tensor([True, False]))
    bar.update(14.0, ENV)  # after close: nothing
    return stream.getvalue()


def test_silent_when_stderr_is_not_a_terminal() -> None:
    assert run_bar(io.StringIO()) == ""


def test_silent_with_quiet_even_on_a_terminal() -> None:
    assert run_bar(Terminal(), enabled=False) == ""


def test_shows_time_speed_hottest_motor_and_walking_on_a_terminal() -> None:
    text = run_bar(Terminal())
    last = text.strip().split("\r")[-1]
    assert last.startswith("endurance:  70%") and "42/60 s simulated" in last, last
    assert "second, " in last and "x real time" in last, last
    assert "hottest joint1 41.0 C" in last and "walking 1/2" in last, last  # the walking robot's motor
    assert "yaw +0.10 rad/s" in last, last  # the walking robot's heading alone
    assert "first, " in text and "hottest joint0 55.0 C, yaw +0.15 rad/s, walking 2/2" in text
    assert text.endswith("\n")  # closed: the terminal's next line starts clean


def test_forced_on_draws_into_any_stream_and_throttles() -> None:
    stream = io.StringIO()
    with SimProgress(10.0, desc="play", enabled=True, file=stream) as bar:
        for step in range(1, 201):  # 200 steps in much less than REDRAW_S: one redraw, at the first
            bar.update(step * 0.02, ENV)
        drawn = stream.getvalue().count("s simulated")
        bar.finish(4.0, ENV)
    assert drawn == 2, stream.getvalue()  # tqdm's empty bar at its start, then the first update's
    assert "4/10 s simulated" in stream.getvalue().split("\r")[-1]


@pytest.mark.parametrize("module", ["endurance", "sim2sim", "robustness"])
def test_long_commands_take_quiet(module: str) -> None:
    import importlib

    parse_args = importlib.import_module(f"legged_thermal.eval.{module}").parse_args
    assert parse_args(["--quiet"]).quiet and not parse_args([]).quiet


def test_play_takes_quiet_and_no_plots() -> None:
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("play_script", Path(__file__).parent.parent / "play.py")
    play = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(play)
    args = play.parse_args(["--quiet", "--no-plots"])
    assert args.quiet and args.no_plots
    args = play.parse_args([])
    assert not args.quiet and not args.no_plots


def test_a_run_reports_to_the_bar() -> None:
    """scenario.run feeds the bar each step: the end shows the whole run and every robot walking."""
    from legged_thermal.cli import policy_path
    from legged_thermal.eval.scenario import load_policy_for_eval, run
    from legged_thermal.scenario.config import Scenario

    scenario = Scenario(minutes=0.5 / 60.0, num_envs=2, backend="mujoco", warmup_s=0.1)
    env, policy, spec = load_policy_for_eval(policy_path("a1_thermal"), scenario, "cpu")
    stream = Terminal()
    with SimProgress(0.5, desc="endurance", file=stream) as bar:
        result = run(env, policy, scenario, t_protect=float(spec["t_max_C"]), progress=bar)
    last = stream.getvalue().strip().split("\r")[-1]
    assert result["falls"] == 0
    assert last.startswith("endurance: 100%") and "walking 2/2" in last, last
    joint, temperature = hottest_motor(env)
    assert f"hottest {joint} {temperature:.1f} C" in last, last


def test_calibration_takes_quiet(capsys: pytest.CaptureFixture[str]) -> None:
    from legged_thermal.eval.calibrate import main

    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0 and "--quiet" in capsys.readouterr().out
