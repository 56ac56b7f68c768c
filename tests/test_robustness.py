"""The robustness evaluation: each condition builds the env it says (read back from the simulator), the
pushes follow their schedule, and short runs give a well-formed table and JSON (CPU)."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import torch

from legged_thermal.cli import policy_path
from legged_thermal.eval.robustness import (
    CONDITIONS,
    PUSH_DURATION_S,
    PUSH_PERIOD_S,
    PUSH_START_S,
    Condition,
    condition_env,
    push_schedule,
    run_condition,
)
from legged_thermal.eval.robustness import main as robustness_main
from legged_thermal.learning.export import read_policy_spec
from legged_thermal.scenario.config import Scenario
from legged_thermal.sim.robot import JOINT_NAMES

ROBOT_MASS = 12.453  # [kg], both A1 models (resources/robots/a1_menagerie/README.md)
NOMINAL_DAMPING = 0.01  # [N m s/rad], the project's MJCF
BASE = Scenario(minutes=2.0 / 60.0, num_envs=2, backend="mujoco")
ROW_KEYS = {
    "condition",
    "description",
    "settings",
    "num_envs",
    "falls",
    "tripped",
    "nonfinite_resets",
    "vx_error_mean",
    "yaw_rate_mean",
    "curve",
    "hottest_motor",
    "peak_temperature_C",
    "error",
    "wall_s",
}


@pytest.fixture(scope="module")
def policy() -> tuple[Any, dict]:
    return read_policy_spec(policy_path("a1_thermal"))


def by_name(name: str) -> Condition:
    return next(c for c in CONDITIONS if c.name == name)


def test_the_conditions_the_issue_asks_for() -> None:
    names = [c.name for c in CONDITIONS]
    assert len(set(names)) == len(names)
    friction = [c.joint_friction_Nm for c in CONDITIONS if c.joint_friction_Nm is not None]
    damping = [c.joint_damping_Nms for c in CONDITIONS if c.joint_damping_Nms is not None]
    assert len(friction) >= 3 and max(friction) == 0.3 and max(damping) == 0.5
    assert {c.latency_s for c in CONDITIONS} >= {0.02, 0.04}
    assert {c.scenario.get("payload") for c in CONDITIONS} >= {0.0, 5.0}
    pushes = [c.push_N for c in CONDITIONS if c.push_N]
    assert min(pushes) == 40.0 and max(pushes) == 60.0
    assert any(c.scenario.get("terrain") == "rough" for c in CONDITIONS)
    assert any(c.scenario.get("robot") == "a1_menagerie" for c in CONDITIONS)


@pytest.mark.parametrize("condition", CONDITIONS, ids=lambda c: c.name)
def test_each_condition_builds_its_env(condition: Condition, policy: tuple[Any, dict]) -> None:
    env, _, scenario = condition_env(condition, *policy, dataclasses.replace(BASE, num_envs=1), "cpu")
    sim = env.sim
    m = sim.model
    friction = condition.joint_friction_Nm
    damping = condition.joint_damping_Nms
    if scenario.robot == "a1":  # Menagerie's own passive joints are checked in test_sim2sim
        np.testing.assert_allclose(m.dof_frictionloss[6:], 0.0 if friction is None else friction)
        np.testing.assert_allclose(m.dof_damping[6:], NOMINAL_DAMPING if damping is None else damping)
    np.testing.assert_allclose(sim._strength, condition.motor_strength or 1.0)
    assert sim._delay.tolist() == [round(condition.latency_s / 0.02)]
    assert float(sim.total_mass[0]) == pytest.approx(ROBOT_MASS + condition.scenario.get("payload", 3.0))
    assert sim.cfg.robot == condition.scenario.get("robot", "a1")
    assert (sim.terrain is not None) == (condition.scenario.get("terrain") == "rough")


def test_pushes_alternate_sideways_on_their_schedule() -> None:
    """A robot yawed by 90 degrees (facing +y): its left is -x, so the first push is along -x."""
    dt, force = 0.02, 60.0
    yaw = math.pi / 2
    quat = torch.tensor([[0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]])
    applied: dict[int, torch.Tensor] = {}
    step_now = 0

    def set_external_force(mask: torch.Tensor, f: torch.Tensor) -> None:
        applied[step_now + 1] = f.clone()  # in effect from the next control step

    sim = SimpleNamespace(base_quat=quat, set_external_force=set_external_force)
    env = SimpleNamespace(num_envs=1, device="cpu", all_envs=torch.ones(1, dtype=torch.bool), sim=sim)
    perturb = push_schedule(force, dt)
    start, period, duration = (round(x / dt) for x in (PUSH_START_S, PUSH_PERIOD_S, PUSH_DURATION_S))
    for step_now in range(start + 3 * period - 1):  # up to the step before the fourth push
        perturb(env, step_now)
    for k, sign in enumerate((1.0, -1.0, 1.0)):
        first = start + k * period
        for step in range(first, first + duration):
            torch.testing.assert_close(
                applied[step], torch.tensor([[-sign * force, 0.0, 0.0]]), atol=1e-4, rtol=0
            )
        assert applied[first + duration].abs().max() == 0.0  # the push ends
    assert min(applied) == start  # nothing before the first push
    assert len(applied) == 3 * (duration + 1)  # set only when a push starts, lasts or ends


def test_a_short_run_has_statistics(policy: tuple[Any, dict]) -> None:
    """2 s with a 1 s warm-up: every statistic has samples."""
    row = run_condition(by_name("latency_20ms"), *policy, dataclasses.replace(BASE, warmup_s=1.0), "cpu")
    assert set(row) == ROW_KEYS
    assert (
        row["error"] is None and row["falls"] == 0 and row["nonfinite_resets"] == 0 and row["num_envs"] == 2
    )
    assert 0.0 <= row["vx_error_mean"] < 1.0
    assert row["hottest_motor"] in JOINT_NAMES and row["peak_temperature_C"] >= 35.0  # from 35 C
    assert row["settings"]["latency_s"] == 0.02


def test_a_condition_that_cannot_run_says_so(policy: tuple[Any, dict]) -> None:
    row = run_condition(Condition("odd", "30 ms", latency_s=0.03), *policy, BASE, "cpu")
    assert set(row) == ROW_KEYS
    assert "latency 0.03 s" in row["error"]
    assert all(row[k] is None for k in ("falls", "vx_error_mean", "hottest_motor", "peak_temperature_C"))


def test_cli_table_and_json(capsys: pytest.CaptureFixture[str]) -> None:
    """1 s is within the 3 s warm-up: the statistics have no samples and are null, the falls are counted."""
    args = ["--policy", "a1_thermal", "--seconds", "1", "--num-envs", "2", "--json"]
    assert robustness_main([*args, "--condition", "nominal", "--condition", "payload_5kg"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.strip().splitlines()
    assert lines[1].split()[:7] == ["condition", "falls", "vx", "error", "yaw", "rate", "hottest"]
    assert [line.split()[0] for line in lines[2:4]] == ["nominal", "payload_5kg"]
    result = json.loads(lines[-1])
    assert [row["condition"] for row in result["rows"]] == ["nominal", "payload_5kg"]
    for row in result["rows"]:
        assert set(row) == ROW_KEYS and row["error"] is None and row["falls"] == 0
        assert row["vx_error_mean"] is None and row["peak_temperature_C"] is None
    assert result["seconds"] == 1.0 and result["num_envs"] == 2 and result["push"]["duration_s"] == 0.2
    assert captured.err == ""  # no progress when stderr is not a terminal


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policy", "no_such_policy"], "--policy 'no_such_policy'"),
        (["--seconds", "0"], "--seconds: expected a number > 0, got '0'"),
        (["--seconds", "-5"], "--seconds: expected a number > 0, got '-5'"),
        (["--num-envs", "0"], "--num-envs: expected an integer >= 1, got '0'"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    args: list[str], message: str, exit_status: Callable, capsys: pytest.CaptureFixture[str]
) -> None:
    assert exit_status(robustness_main, args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
