"""The governor's rests in an evaluation: lying down, resting at no torque and standing up again."""

from __future__ import annotations

import pytest
import torch

from legged_thermal.cli import policy_path
from legged_thermal.eval.resting import LIE_DOWN, POLICY, REST, STAND_UP, RestPostures
from legged_thermal.eval.scenario import load_policy_for_eval
from legged_thermal.scenario.config import Scenario
from legged_thermal.thermal.governor import GovernorConfig, RestConfig, load_governor_config


@pytest.fixture(scope="module")
def rested() -> dict:
    """Two robots of a1_baseline on plain MuJoCo: robot 0 walks 2 s, is told to lie for 5 s, then to walk
    again for 4 s; robot 1 walks throughout. The trace of what happened."""
    scenario = Scenario(minutes=1.0, num_envs=2, backend="mujoco")
    env, policy, _ = load_policy_for_eval(policy_path("a1_baseline"), scenario, "cpu")
    config = RestConfig()
    postures = RestPostures(env, config)
    steps = {"walk": round(2.0 / env.dt), "lie": round(5.0 / env.dt), "again": round(4.0 / env.dt)}
    trace: dict[str, list] = {
        k: [] for k in ("phase", "height", "tau", "trunk", "thighs", "done", "same", "terminated")
    }
    lie = torch.tensor([False, False])
    with torch.inference_mode():
        obs = env.get_observations()
        for step in range(sum(steps.values())):
            lie[0] = steps["walk"] <= step < steps["walk"] + steps["lie"]
            wanted = policy(obs["policy"])
            actions = postures.actions(wanted)
            trace["same"].append(bool(torch.equal(actions[1], wanted[1])))
            obs, _, dones, _ = env.step(actions)
            postures.update(lie, dones)
            trace["phase"].append(int(postures.phase[0]))
            trace["height"].append(float(env.sim.base_height[0]))
            trace["tau"].append(float(env.sim.torque_rms[0].square().mean().sqrt()))
            trace["trunk"].append(bool(env.sim.trunk_contact[0]))
            trace["thighs"].append(bool(env.sim.thigh_contact[0].any()))
            trace["done"].append(bool(dones.any()))
            trace["terminated"].append(bool(env._terminated()[0]))
    return {"trace": trace, "steps": steps, "postures": postures, "env": env, "config": config}


def test_a_rest_lies_down_cools_and_stands_up_again(rested) -> None:
    """The phases follow each other as configured; resting, the trunk is on the ground at almost no torque
    and the episode goes on; after the stand-up the robot walks at its height again."""
    trace, steps, postures, env = rested["trace"], rested["steps"], rested["postures"], rested["env"]
    config: RestConfig = rested["config"]
    phase = trace["phase"]
    start = steps["walk"]  # the update after this step sees the first lie
    assert set(phase[:start]) == {POLICY} and phase[start] == LIE_DOWN
    lie_steps = round(config.lie_s / env.dt)
    assert phase[start + lie_steps - 1] == LIE_DOWN and phase[start + lie_steps] == REST
    up = start + steps["lie"]
    assert phase[up - 1] == REST and phase[up] == STAND_UP
    stand = round((config.stand_s + config.hold_s) / env.dt)
    assert phase[up + stand - 1] == STAND_UP and set(phase[up + stand :]) == {POLICY}
    resting = slice(start + lie_steps + 25, up)  # settled on the belly
    assert all(trace["trunk"][resting]) and max(trace["height"][resting]) < 0.1
    assert max(trace["tau"][resting]) < 0.2  # N m RMS: damping only, the motors cool
    walking_tau = sum(trace["tau"][:start]) / start
    assert walking_tau > 3.0
    assert not any(trace["done"]) and trace["same"] == [True] * len(phase)
    assert min(trace["height"][up + stand + 50 :]) > 0.15
    # With the stand-up gains it stands up tall and clear of the ground before the policy takes over.
    handover = up + stand - 1
    assert trace["height"][handover] > 0.25
    assert not trace["trunk"][handover] and not trace["thighs"][handover]
    assert int(postures.rests[0]) == 1 and int(postures.rests[1]) == 0
    # Resting, a low trunk on the ground is no fall; the same pose while walking is one.
    assert not any(trace["terminated"][resting])
    with torch.inference_mode():
        env.sim.reset_envs(env.all_envs, torch.tensor(config.lying_pose).repeat(2, 4), torch.zeros(2, 12))
        for _ in range(100):
            env.sim.step(torch.tensor(config.lying_pose).repeat(2, 4))
        env.resting.copy_(torch.tensor([True, False]))
        assert env._terminated().tolist() == [False, True]


def test_a_restarted_robot_goes_back_to_the_policy(rested) -> None:
    env = rested["env"]
    postures = RestPostures(env, RestConfig())
    with torch.inference_mode():
        postures.update(torch.tensor([True, True]), torch.tensor([False, False]))
        assert postures.phase.tolist() == [LIE_DOWN, LIE_DOWN] and env.resting.tolist() == [True, True]
        postures.update(torch.tensor([True, True]), torch.tensor([True, False]))
        assert postures.phase.tolist() == [POLICY, LIE_DOWN] and env.resting.tolist() == [False, True]


def test_rest_config_is_checked() -> None:
    assert load_governor_config().rest == GovernorConfig().rest == RestConfig()
    with pytest.raises(ValueError, match="lying_pose"):
        RestConfig(lying_pose=(0.0, 1.2))
    with pytest.raises(ValueError, match="stand_s"):
        RestConfig(stand_s=0.0)
