"""The shipped policies: they load into today's environment and walk, with no training (CPU, MuJoCo)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from legged_thermal.cli import policy_path
from legged_thermal.config import build
from legged_thermal.envs.a1_thermal import A1ThermalEnv
from legged_thermal.envs.config import TaskConfig
from legged_thermal.envs.tasks import TASKS
from legged_thermal.eval.scenario import load_policy_for_eval
from legged_thermal.learning import rebuild
from legged_thermal.learning.checkpoint import (
    METADATA_KEY,
    SpecMismatchError,
    curriculum_start,
    load_checkpoint,
    rebuilt_note,
)
from legged_thermal.learning.export import export_policy
from legged_thermal.learning.runner import INIT_FROM_LOAD_CFG, ResumableRunner, make_runner
from legged_thermal.resources import default_policy, resource_path, shipped_policy
from legged_thermal.scenario.config import Scenario

# Each shipped policy and the band its forward speed falls in for a 1 m/s command (docs/RESULTS.md, 30-minute
# runs: 0.95-0.98 m/s); the thermal-aware bands are wider, the bands only catch a policy that
# stands, trots in place or runs away.
SHIPPED_SPEEDS = {"a1_baseline": (0.8, 1.2), "a1_thermal": (0.7, 1.1), "a1_thermal_adaptive": (0.7, 1.1)}
SOURCE = "a1_thermal_adaptive"
"""A shipped thermal-aware export of one actor (not mirror-averaged), to rebuild a checkpoint from."""


@pytest.mark.parametrize("task", sorted(SHIPPED_SPEEDS))
def test_a_shipped_policy_walks_near_the_commanded_speed(task: str) -> None:
    path = policy_path(task)
    assert path == shipped_policy(task) and path.is_file()
    assert default_policy().is_file()
    scenario = Scenario(minutes=4.0 / 60.0, num_envs=2, warmup_s=0.0, backend="mujoco")
    env, policy, spec = load_policy_for_eval(path, scenario, "cpu")
    assert spec["task"] == task
    obs = env.get_observations()
    speeds = []
    with torch.inference_mode():
        for step in range(200):  # 4 s at 1 m/s with 3 kg on the back
            obs, _, dones, _ = env.step(policy(obs["policy"]))
            assert not dones.any(), f"a robot fell at step {step}"
            if step >= 100:
                speeds.append(env.sim.base_lin_vel_b[:, 0].clone())
    mean_vx = torch.stack(speeds).mean().item()
    low, high = SHIPPED_SPEEDS[task]
    assert low < mean_vx < high, mean_vx


def _thermal_task_actor_from(checkpoint: Path) -> tuple[A1ThermalEnv, ResumableRunner, torch.nn.Module]:
    """A 2-env a1_thermal env, the runner that ``--init-from`` starts, its actor (TorchScript, eval mode)."""
    cfg = build(TaskConfig, TASKS.get("a1_thermal").files(), ["env.num_envs=2"])
    env = A1ThermalEnv(cfg, device="cpu", backend="mujoco")
    runner = make_runner(env, cfg.train, None, "cpu")
    runner.load(str(checkpoint), load_cfg=INIT_FROM_LOAD_CFG, ignore_spec_keys=("task",))
    runner.alg.eval_mode()
    return env, runner, runner.alg.get_policy().as_jit().eval()


@pytest.mark.parametrize("name", ["a1_baseline", "a1_thermal"])
def test_a_shipped_training_checkpoint_starts_the_thermal_task(name: str, tmp_path: Path) -> None:
    """``train.py --task a1_thermal --init-from resources/policies/NAME/checkpoint.pt`` loads (networks and
    optimiser states), and its networks, exported as policy.json says (mirror-averaged or not), act as the
    shipped export does: the export came from it."""
    checkpoint = resource_path("policies", name, "checkpoint.pt")
    data = load_checkpoint(checkpoint, map_location="cpu")
    assert "rebuilt_from" not in data[METADATA_KEY] and data[METADATA_KEY]["spec"]["task"] == name
    assert data["iter"] > 0 and curriculum_start(data) == data["iter"] + 1
    env, runner, _ = _thermal_task_actor_from(checkpoint)
    shipped = json.loads(shipped_policy(name).with_name("policy.json").read_text())
    again = export_policy(
        runner.alg.get_policy(),
        env.policy_spec(),
        tmp_path,
        mirror_averaged=shipped.get("mirror_averaged", False),
    )
    exported = torch.jit.load(str(shipped_policy(name)))
    history = env.get_observations()["policy"] + 0.1 * torch.randn(2, 342)
    with torch.no_grad():
        torch.testing.assert_close(torch.jit.load(str(again))(history), exported(history))


def test_a_checkpoint_rebuilt_from_a_thermal_export_acts_as_the_export(tmp_path: Path) -> None:
    """``python -m legged_thermal.learning.rebuild``: a thermal-aware export (a1_thermal_adaptive's, one
    actor) with the baseline's critic, noise and optimisers loads as ``--init-from`` does and acts exactly
    as the export, not as the donor."""
    donor_path = resource_path("policies", "a1_baseline", "checkpoint.pt")
    out = tmp_path / "model_0.pt"
    rebuild.main(["--policy", str(shipped_policy(SOURCE)), "--donor", str(donor_path), "--out", str(out)])
    donor, rebuilt = load_checkpoint(donor_path, map_location="cpu"), load_checkpoint(out)
    # Its own record: the export's task, no iterations of its own, where its parts came from
    assert rebuilt["iter"] == 0 and rebuilt[METADATA_KEY]["spec"]["task"] == SOURCE
    assert rebuilt[METADATA_KEY]["rebuilt_from"] == {
        "policy": str(shipped_policy(SOURCE)),
        "donor": str(donor_path),
        "donor_task": "a1_baseline",
        "donor_iteration": donor["iter"],
        "std": None,
    }
    assert curriculum_start(rebuilt) == 0 and curriculum_start(donor) == donor["iter"] + 1
    assert rebuilt_note(out, rebuilt).startswith(f"note: {out} is rebuilt from the export")
    assert rebuilt_note(donor_path, donor) is None
    for key, value in donor["critic_state_dict"].items():
        assert torch.equal(rebuilt["critic_state_dict"][key], value), key
    env, _, actor = _thermal_task_actor_from(out)
    history = env.get_observations()["policy"] + 0.1 * torch.randn(2, 342)
    with torch.no_grad():
        actions = actor(history)
        torch.testing.assert_close(actions, torch.jit.load(str(shipped_policy(SOURCE)))(history))
        assert not torch.allclose(actions, torch.jit.load(str(shipped_policy("a1_baseline")))(history))

    noisy = rebuild.rebuild_checkpoint(shipped_policy(SOURCE), donor, std=0.3)
    assert torch.equal(noisy["actor_state_dict"]["distribution.std_param"], torch.full((12,), 0.3))
    with pytest.raises(ValueError, match="std must be a positive"):
        rebuild.rebuild_checkpoint(shipped_policy(SOURCE), donor, std=0.0)


def test_a_mirror_averaged_export_is_not_rebuilt(tmp_path: Path) -> None:
    """The mean of an actor and its mirror image is no single actor: rebuild says so and names the flag."""
    policy = tmp_path / "policy.pt"
    shutil.copy(shipped_policy(SOURCE), policy)
    spec = json.loads(shipped_policy(SOURCE).with_name("policy.json").read_text())
    policy.with_name("policy.json").write_text(json.dumps({**spec, "mirror_averaged": True}))
    donor = load_checkpoint(resource_path("policies", "a1_baseline", "checkpoint.pt"), map_location="cpu")
    with pytest.raises(ValueError, match=r"policy\.json mirror_averaged is true"):
        rebuild.rebuild_checkpoint(policy, donor)


@pytest.mark.parametrize("name", ["a1_thermal_adaptive"])
def test_the_shipped_rebuilt_checkpoints_say_so(name: str) -> None:
    """a1_thermal_adaptive's checkpoint is rebuilt (docs/RESULTS.md, "Shipped policies"): it names its own
    task, no iterations and the baseline it took the critic from, so a fine-tune starts the curricula at 0."""
    data = load_checkpoint(resource_path("policies", name, "checkpoint.pt"), map_location="cpu")
    source = data[METADATA_KEY]["rebuilt_from"]
    assert data[METADATA_KEY]["spec"]["task"] == name and data["iter"] == 0 and curriculum_start(data) == 0
    assert source["policy"] == f"resources/policies/{name}/policy.pt"
    # The donor: the baseline shipped then, at its iteration 180 (docs/RESULTS.md, "Shipped policies")
    assert source["donor_task"] == "a1_baseline" and source["donor_iteration"] == 180


def test_rebuilding_from_an_export_for_other_observations_names_the_difference(tmp_path: Path) -> None:
    policy = shipped_policy("a1_thermal")
    shutil.copy(policy, tmp_path / "policy.pt")
    spec = json.loads(policy.with_name("policy.json").read_text())
    (tmp_path / "policy.json").write_text(json.dumps({**spec, "history_length": 5}))
    donor = load_checkpoint(resource_path("policies", "a1_baseline", "checkpoint.pt"), map_location="cpu")
    with pytest.raises(SpecMismatchError, match=r"policy\.json history_length: stored 5 != expected 6"):
        rebuild.rebuild_checkpoint(tmp_path / "policy.pt", donor)
