"""The runaway survey (``python -m legged_thermal.eval.runaways``) and the per-env record of the
randomisation it reads (``RandomisationManager.track``), on plain MuJoCo with a few robots."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import torch

ROBOTS, STEPS = 8, 40


def survey(tmp_path: Path, *extra: str) -> dict[str, Any]:
    from legged_thermal.eval.runaways import main

    out = tmp_path / "runaways.json"
    argv = ["--device", "cpu", "--backend", "mujoco", "--num-envs", str(ROBOTS), "--steps", str(STEPS)]
    result = main([*argv, "--out", str(out), *extra])
    assert json.loads(out.read_text()) == json.loads(json.dumps(result))  # the file holds what was printed
    return result


def test_a_low_runaway_bound_puts_walking_robots_back_and_the_survey_counts_them(tmp_path: Path) -> None:
    bound = 0.6  # [m/s]: the shipped policy walks at up to 1.2 m/s, so robots cross it
    result = survey(tmp_path, "--set", f"sim.runaway_lin_speed={bound}", "--fast", "0.4", "--events", "5")
    put_back, fast = result["put_back"], result["fast"]
    assert put_back["robots"] > 0
    assert put_back["per_step"] == pytest.approx(put_back["robots"] / STEPS, abs=1e-4)
    assert sum(put_back["each_step"]) == put_back["robots"] and len(put_back["each_step"]) == STEPS
    assert result["env_steps"] == ROBOTS * STEPS
    # Every robot faster than the bound was put back, so none of the others is faster.
    assert fast["max_speed_mps"] <= bound + 1e-6
    assert fast["crossings"] > 0 and fast["robot_steps"] >= fast["crossings"]
    kinds = {event["kind"] for event in result["events"]}
    assert kinds <= {"put_back", "fast"} and len(result["events"]) == 5
    features = result["features"]
    assert features["episode_age_s"]["put_back"] is not None
    # A robot put back is described as it was before: not in the standing pose it was put back in.
    assert features["speed_before_mps"]["put_back"] > 0.0
    for name in ("joint_armature", "external_force", "pd_gain_scale"):
        assert set(features[f"randomisation/{name}"]) == {"put_back", "fast", "all"}


def test_without_runaways_the_put_back_means_are_null(tmp_path: Path) -> None:
    result = survey(tmp_path, "--action-std", "0", "--events", "0")
    assert result["put_back"] == {"robots": 0, "per_step": 0.0, "each_step": [0] * STEPS}
    assert all(means["put_back"] is None for means in result["features"].values())
    assert all(means["all"] is not None for means in result["features"].values())
    assert result["events"] == []
    assert result["run_info"]["seed"] == 0 and result["overrides"] == []


def test_every_term_is_drawn_at_its_full_range_per_robot(tmp_path: Path) -> None:
    from legged_thermal.eval.runaways import full_range_env

    env = full_range_env("a1_thermal", 64, "cpu", "mujoco", 0, [])
    assert env.randomisation.scale == 1.0
    held = env.randomisation.in_effect
    assert held is not None
    friction = held["ground_friction"].flatten()
    assert friction.shape == (64,) and friction.std() > 0.1  # one draw each over 0.2-1.25, not the nominal
    strength = held["motor_strength"]
    assert strength.min() >= 0.8 - 1e-6 and strength.max() <= 1.2 + 1e-6 and strength.std() > 0.05


def test_track_keeps_each_robots_draw_until_it_takes_a_new_one() -> None:
    from legged_thermal.config import build
    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.envs.tasks import TASKS

    cfg = build(TaskConfig, TASKS.get("a1_thermal").files(), ["env.num_envs=6"])
    env = A1ThermalEnv(cfg, device="cpu", backend="mujoco")
    manager = env.randomisation
    assert manager.in_effect is None  # training keeps no record
    manager.set_curriculum(1.0)  # the full range, not the nominal value of the curriculum's start
    manager.track()
    manager.apply("reset", env, env.all_envs)
    first = manager.in_effect["pd_gain_scale"].clone()
    mask = torch.tensor([True, False, True, False, False, False])
    manager.apply("reset", env, mask)
    now = manager.in_effect["pd_gain_scale"]
    drawn = manager.last_samples["pd_gain_scale"]
    assert torch.equal(now[mask], drawn[mask])
    assert torch.equal(now[~mask], first[~mask])
    assert not torch.equal(now[mask], first[mask])


def test_the_training_ground_keeps_8192_robots_near_the_heightfield_centre() -> None:
    """MuJoCo-Warp's heightfield collisions run in float32 in the field's frame: the task's grid and tile
    stay within about 25 m of the centre, and its robots are moved back by whole tiles."""
    from legged_thermal.config import build
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.envs.tasks import TASKS
    from legged_thermal.sim.terrain import make_ground

    cfg = build(TaskConfig, TASKS.get("a1_thermal").files(), ["env.num_envs=8192"])
    origins, terrain = make_ground(cfg.sim, 8192, 0)
    assert cfg.sim.terrain_wrap and terrain is not None
    assert abs(origins[:, :2]).max() < 12.0
    assert max(terrain.half_x, terrain.half_y) < 25.0
