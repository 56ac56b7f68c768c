"""The command evaluation: the tracking statistic on a hand-computed trace, the range flags, bad input,
and short runs that give a well-formed table and JSON (CPU)."""

from __future__ import annotations

import json
from typing import Any

import pytest
import torch

from legged_thermal.cli import policy_path, run_main
from legged_thermal.eval.commands import (
    AXES,
    COMMANDS,
    inside,
    paper_ranges,
    run_command,
    track,
    tracking,
    training_ranges,
)
from legged_thermal.eval.commands import main as commands_main
from legged_thermal.eval.scenario import load_policy_for_eval
from legged_thermal.learning.export import read_policy_spec
from legged_thermal.scenario.config import Scenario
from legged_thermal.scenario.tally import curve, summarise

STATS = {f"{a}_error_mean" for a in AXES} | {f"{a}_mean" for a in AXES}
ROW_KEYS = {
    "command",
    "description",
    "velocity",
    "in_training_range",
    "in_paper_range",
    "num_envs",
    "falls",
    "tripped",
    "curve",
    "nonfinite_resets",
    *STATS,
    "samples",
    "error",
    "wall_s",
}


def by_name(name: str) -> Any:
    return next(c for c in COMMANDS if c.name == name)


def test_tracking_by_hand() -> None:
    """Window 2, warm-up to step 3: steps 3, 4, 5 count; robot 1 stops after step 4."""
    vx = [[0.0, 0.0], [0.0, 0.0], [0.4, 1.0], [0.6, 1.0], [1.0, 3.0], [1.2, 9.0]]
    trace = torch.zeros(6, 2, 3)
    trace[:, :, 0] = torch.tensor(vx)
    trace[:, :, 2] = -0.5  # turning right throughout
    walking = torch.ones(6, 2, dtype=torch.bool)
    walking[4:, 1] = False
    stats = tracking(trace, walking, (1.0, 0.0, 0.5), start_step=3, window=2)
    # moving averages of v_x at steps 3, 4, 5: robot 0 0.5, 0.8, 1.1; robot 1 1.0 (then stopped)
    assert stats["samples"] == 4
    assert stats["vx_error_mean"] == pytest.approx((0.5 + 0.2 + 0.1 + 0.0) / 4)
    assert stats["vx_mean"] == pytest.approx((0.6 + 1.0 + 1.2 + 1.0) / 4)  # of the raw v_x
    assert stats["vy_error_mean"] == 0.0 and stats["vy_mean"] == 0.0
    assert stats["yaw_rate_error_mean"] == pytest.approx(1.0) and stats["yaw_rate_mean"] == -0.5


def test_tracking_without_samples_is_null() -> None:
    trace = torch.ones(6, 2, 3)
    for walking, start in ((torch.zeros(6, 2, dtype=torch.bool), 0), (torch.ones(6, 2, dtype=torch.bool), 6)):
        stats = tracking(trace, walking, (1.0, 0.0, 0.0), start_step=start, window=2)
        assert stats["samples"] == 0 and all(stats[k] is None for k in STATS)


def test_range_flags() -> None:
    """The a1_thermal task trains v_x -0.5 to 1.2, v_y +-0.3, yaw +-0.6; every command lies in the paper's."""
    training, paper = training_ranges("a1_thermal"), paper_ranges()
    assert training == {"lin_vel_x": (-0.5, 1.2), "lin_vel_y": (-0.3, 0.3), "ang_vel_yaw": (-0.6, 0.6)}
    assert paper == {"lin_vel_x": (-1.0, 1.2), "lin_vel_y": (-0.6, 0.6), "ang_vel_yaw": (-1.0, 1.0)}
    outside = {c.name for c in COMMANDS if not inside(c.velocity, training)}
    assert outside == {"left_0.6", "right_0.6", "turn_left_1.0", "turn_right_1.0"}
    assert all(inside(c.velocity, paper) for c in COMMANDS)
    assert len({c.name for c in COMMANDS}) == len(COMMANDS)


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (["--command", "sideways"], "forward_0.5"),  # the valid names are listed
        (["--seconds", "0"], "'0'"),
        (["--num-envs", "0"], "'0'"),
        (["--policy", "no_such_policy"], "no_such_policy"),
    ],
)
def test_bad_input_gets_one_line(args: list[str], names: str, capsys: pytest.CaptureFixture[str]) -> None:
    try:
        code = run_main(lambda: commands_main(args))
    except SystemExit as exit_:
        code = exit_.code
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and ": error: " in lines[0] and names in lines[0]


def test_the_statistic_is_the_endurance_tallys_for_vx() -> None:
    """v_x of the run is what the endurance tally computes (2 robots, 1 s warm-up, 2 s)."""
    source, spec = read_policy_spec(policy_path("a1_thermal"))
    scenario = Scenario(
        minutes=2.0 / 60.0, num_envs=2, warmup_s=1.0, backend="mujoco", command=(0.8, 0.3, 0.5)
    )
    env, policy, _ = load_policy_for_eval(source, scenario, "cpu")
    tally, trace, walking = track(env, policy, scenario, float(spec["t_max_C"]), None)
    stats = tracking(trace, walking, scenario.command, start_step=tally.warmup_steps)
    summary = summarise(tally)
    assert stats["samples"] == summary["samples"] > 0
    assert stats["vx_error_mean"] == pytest.approx(summary["vx_error_mean"], abs=2e-4)
    assert stats["vx_mean"] == pytest.approx(summary["vx_mean"], abs=2e-4)
    assert stats["yaw_rate_error_mean"] == pytest.approx(summary["yaw_rate_error_mean"], abs=2e-4)
    assert stats["yaw_rate_mean"] == pytest.approx(summary["yaw_rate_mean"], abs=2e-4)
    assert summary["yaw_rate_command"] == 0.5 and summary["curve"] is None  # a turning command


@pytest.mark.parametrize(
    ("command", "error", "expected"),
    [
        ((1.0, 0.0, 0.0), 0.06, True),
        ((1.0, 0.0, 0.0), 0.04, False),
        ((0.0, 0.0, 0.6), 0.3, None),
        ((1.0, 0.0, 0.0), None, None),
    ],
)
def test_a_straight_command_walked_with_a_yaw_rate_error_is_a_curve(
    command: tuple[float, float, float], error: float | None, expected: bool | None
) -> None:
    assert curve(command, error) is expected


def test_a_command_that_cannot_run_says_so() -> None:
    source, spec = read_policy_spec(policy_path("a1_thermal"))
    spec = {k: v for k, v in spec.items() if k != "kp"}
    ranges = {"training": training_ranges("a1_thermal"), "paper": paper_ranges()}
    row = run_command(by_name("left_0.6"), source, spec, Scenario(num_envs=2), "cpu", ranges)
    assert set(row) == ROW_KEYS and "KeyError" in row["error"]
    assert row["in_training_range"] is False and row["in_paper_range"] is True
    assert row["falls"] is None and row["samples"] == 0 and all(row[k] is None for k in STATS)


def test_cli_table_and_json(capsys: pytest.CaptureFixture[str]) -> None:
    """1 s after the 3 s warm-up, 2 robots: every row has its keys, flags and statistics."""
    args = ["--policy", "a1_baseline", "--seconds", "1", "--num-envs", "2", "--device", "cpu", "--json"]
    assert commands_main([*args, "--command", "forward_1.0", "--command", "turn_right_1.0"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[1].split()[:3] == ["command", "v_x", "v_y"]
    assert [line.split()[0] for line in lines[2:4]] == ["forward_1.0", "turn_right_1.0"]
    result = json.loads(lines[-1])
    assert (result["seconds"], result["num_envs"], result["task"]) == (1.0, 2, "a1_baseline")
    assert result["training_range"]["ang_vel_yaw"] == [-0.6, 0.6] and "git_commit" in result["run_info"]
    forward, turn = result["rows"]
    assert (forward["in_training_range"], turn["in_training_range"]) == (True, False)
    assert forward["in_paper_range"] and turn["in_paper_range"]
    assert forward["velocity"] == [1.0, 0.0, 0.0] and turn["velocity"] == [0.0, 0.0, -1.0]
    for row in result["rows"]:
        assert set(row) == ROW_KEYS and row["error"] is None and row["num_envs"] == 2
        assert isinstance(row["falls"], int) and isinstance(row["samples"], int)
        for key in STATS:  # null exactly when no robot walked past the warm-up
            assert (row[key] is None) == (row["samples"] == 0)
            assert row[key] is None or isinstance(row[key], float)
