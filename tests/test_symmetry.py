"""Mirror symmetry for rsl-rl's symmetry extension: the mirror maps, and PPO training with them (CPU)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from learning_fakes import FakeEnv, small_cfg
from tensordict import TensorDict

from legged_thermal.learning.config import PPOConfig, SymmetryConfig, TrainConfig
from legged_thermal.learning.export import export_policy, load_exported_policy
from legged_thermal.learning.models import HIO_CODE_KEY, HIO_TARGET_KEY
from legged_thermal.learning.runner import make_runner, train
from legged_thermal.learning.symmetry import (
    VECTOR_SIGNS,
    frame_mirror,
    mirror_a1,
    mirror_actions,
    mirror_observations,
)
from legged_thermal.resources import resource_path

SPEC = json.loads(resource_path("policies", "a1_baseline", "policy.json").read_text())
NAMES, JOINTS = SPEC["obs_names"], SPEC["joint_names"]


class FakeA1Env(FakeEnv):
    """The fake env of learning_fakes with the A1's observation and joint names."""

    def policy_spec(self) -> dict:
        return super().policy_spec() | {"obs_names": NAMES, "joint_names": JOINTS}


def random_obs(batch: int = 5) -> TensorDict:
    return TensorDict(
        {
            "policy": torch.randn(batch, 6 * len(NAMES)),
            "critic": torch.randn(batch, len(NAMES) + 6),
            HIO_TARGET_KEY: torch.randn(batch, len(NAMES) + 3),
            HIO_CODE_KEY: torch.randn(batch, 19),
        },
        batch_size=[batch],
    )


def test_the_mirror_swaps_the_legs_and_flips_the_lateral_quantities() -> None:
    frame = torch.zeros(1, len(NAMES))
    values = {
        "command/vx": 0.8, "command/vy": 0.3, "command/yaw_rate": -0.2, "base_ang_vel/x": 0.4,
        "projected_gravity/y": 0.1, "joint_pos/FL_hip": 0.3, "joint_pos/FL_calf": -0.6,
        "joint_vel/RR_hip": 2.0, "motor_temperature/FL_calf": 0.7, "last_action/RL_thigh": 0.9,
    }  # fmt: skip
    for name, value in values.items():
        frame[0, NAMES.index(name)] = value
    obs = TensorDict({"policy": frame.repeat(1, 6)}, batch_size=[1])
    mirrored = mirror_observations(obs, NAMES)["policy"][0, : len(NAMES)]
    expected = {
        "command/vx": 0.8, "command/vy": -0.3, "command/yaw_rate": 0.2, "base_ang_vel/x": -0.4,
        "projected_gravity/y": -0.1, "joint_pos/FR_hip": -0.3, "joint_pos/FR_calf": -0.6,
        "joint_pos/FL_hip": 0.0, "joint_vel/RL_hip": -2.0, "motor_temperature/FR_calf": 0.7,
        "motor_temperature/FL_calf": 0.0, "last_action/RR_thigh": 0.9,
    }  # fmt: skip
    for name, value in expected.items():
        assert mirrored[NAMES.index(name)].item() == pytest.approx(value), name
    # every frame of the history is mirrored alike
    history = mirror_observations(obs, NAMES)["policy"].reshape(6, len(NAMES))
    assert torch.equal(history, history[:1].expand(6, -1))


def test_the_mirror_is_an_involution_and_leaves_no_recorded_code() -> None:
    obs = random_obs()
    once = mirror_observations(obs, NAMES)
    twice = mirror_observations(once.clone().set(HIO_CODE_KEY, obs[HIO_CODE_KEY]), NAMES)
    for key in ("policy", "critic", HIO_TARGET_KEY):
        assert not torch.allclose(once[key], obs[key]), key
        torch.testing.assert_close(twice[key], obs[key])
    assert torch.isnan(once[HIO_CODE_KEY]).all()
    n = len(NAMES)
    obs["critic"][:, :n] = obs["policy"][:, :n]  # the critic starts with the newest frame
    once = mirror_observations(obs, NAMES)
    torch.testing.assert_close(once["critic"][:, :n], once["policy"][:, :n])
    torch.testing.assert_close(
        once["critic"][:, n:], obs["critic"][:, n:] * torch.tensor([1.0, -1.0, 1.0] * 2)
    )
    torch.testing.assert_close(
        once[HIO_TARGET_KEY][:, n:], obs[HIO_TARGET_KEY][:, n:] * torch.tensor([1.0, -1.0, 1.0])
    )
    actions = torch.randn(4, 12)
    torch.testing.assert_close(mirror_actions(mirror_actions(actions, JOINTS), JOINTS), actions)
    fr_hip, fl_hip = JOINTS.index("FR_hip"), JOINTS.index("FL_hip")
    torch.testing.assert_close(mirror_actions(actions, JOINTS)[:, fr_hip], -actions[:, fl_hip])


def test_the_augmentation_appends_the_mirror_images() -> None:
    obs, actions = random_obs(3), torch.randn(3, 12)
    aug_obs, aug_actions = mirror_a1(FakeA1Env(), obs=obs, actions=actions)
    assert aug_obs.batch_size[0] == 6 and aug_actions.shape == (6, 12)
    torch.testing.assert_close(aug_obs["policy"][:3], obs["policy"])
    torch.testing.assert_close(aug_actions[3:], mirror_actions(actions, JOINTS))
    assert mirror_a1(FakeA1Env(), obs=None, actions=actions)[0] is None


def test_a_frame_without_a_mirror_rule_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="no mirror image 'joint_pos/FL_hip'"):
        frame_mirror(("joint_pos/FR_hip",))
    with pytest.raises(ValueError, match="'payload/mass': no mirror rule"):
        frame_mirror(("payload/mass",))


def test_the_actor_re_encodes_the_rows_without_a_recorded_code() -> None:
    actor = make_runner(FakeA1Env(), small_cfg(), None).alg.actor
    obs = random_obs(4)
    obs[HIO_CODE_KEY] = obs[HIO_CODE_KEY].clone()
    obs[HIO_CODE_KEY][2:] = float("nan")
    latent = actor.get_latent(obs)
    fresh = actor.get_latent(obs.exclude(HIO_CODE_KEY))
    torch.testing.assert_close(latent[2:], fresh[2:])
    assert not torch.allclose(latent[:2], fresh[:2])  # the recorded codes are kept


def test_training_with_symmetry_learns_a_more_symmetric_policy(tmp_path: Path) -> None:
    symmetry = SymmetryConfig(use_data_augmentation=True, use_mirror_loss=True, mirror_loss_coeff=10.0)
    cfg = TrainConfig(ppo=PPOConfig(symmetry=symmetry), runner=small_cfg(max_iterations=6).runner)
    env = FakeA1Env()
    losses: list[float] = []
    train(
        env,
        cfg,
        tmp_path,
        export_spec=env.policy_spec(),
        on_iteration=lambda _, scalars: losses.append(scalars["Loss/symmetry"]),
    )
    assert len(losses) == 6 and all(torch.isfinite(torch.tensor(losses)))
    assert losses[-1] < losses[0], losses


def test_the_joint_mirror_mirrors_the_a1_model() -> None:
    """Mirrored joint angles put every foot at its partner's position reflected in the trunk's x-z plane
    (plain MuJoCo kinematics of resources/robots/a1/a1.xml)."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(resource_path("robots", "a1", "a1.xml")))
    data = mujoco.MjData(model)

    def feet(q: torch.Tensor) -> dict[str, torch.Tensor]:
        for joint, angle in zip(JOINTS, q.tolist(), strict=True):
            data.qpos[model.joint(joint).qposadr[0]] = angle
        mujoco.mj_kinematics(model, data)
        trunk = model.body("trunk").id
        rotation = torch.tensor(data.xmat[trunk]).reshape(3, 3)
        return {
            leg: rotation.T @ (torch.tensor(data.geom(f"{leg}_foot").xpos) - torch.tensor(data.xpos[trunk]))
            for leg in ("FR", "FL", "RR", "RL")
        }

    default = torch.tensor(SPEC["default_joint_pos"], dtype=torch.float64)
    q = default + 0.3 * torch.randn(12, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    mirrored_q = default + mirror_actions((q - default)[None], JOINTS)[0]  # offsets mirror as actions do
    original, mirrored = feet(q), feet(mirrored_q)
    reflect = torch.tensor([1.0, -1.0, 1.0], dtype=torch.float64)
    for leg, partner in (("FR", "FL"), ("FL", "FR"), ("RR", "RL"), ("RL", "RR")):
        torch.testing.assert_close(mirrored[leg], original[partner] * reflect, atol=1e-9, rtol=0)


def test_the_mirror_averaged_export_is_the_mean_of_the_policy_and_its_mirror_image(tmp_path: Path) -> None:
    """Exactly symmetric: acting on a mirrored history gives the mirrored actions (and velocity estimate),
    where the plain export of the same random actor does not; each output is the closed-form mean of the
    two halves, and the ONNX file computes the same."""
    env = FakeA1Env()
    actor = make_runner(env, small_cfg(), None).alg.get_policy().eval()
    plain, _ = load_exported_policy(export_policy(actor, env.policy_spec(), tmp_path / "plain"))
    path = export_policy(actor, env.policy_spec(), tmp_path / "averaged", mirror_averaged=True)
    averaged, spec = load_exported_policy(path, env.policy_spec())
    assert (
        spec["mirror_averaged"]
        and not json.loads((tmp_path / "plain" / "policy.json").read_text())["mirror_averaged"]
    )
    history = torch.randn(16, 6 * len(NAMES))
    mirrored = mirror_observations(TensorDict({"policy": history}, batch_size=[16]), NAMES)["policy"]
    flip = torch.tensor(VECTOR_SIGNS)
    with torch.no_grad():
        torch.testing.assert_close(averaged(mirrored), mirror_actions(averaged(history), JOINTS))
        torch.testing.assert_close(
            averaged.estimate_velocity(mirrored), averaged.estimate_velocity(history) * flip
        )
        assert not torch.allclose(plain(mirrored), mirror_actions(plain(history), JOINTS), atol=1e-3)
        mean = 0.5 * (plain(history) + mirror_actions(plain(mirrored), JOINTS))
        torch.testing.assert_close(averaged(history), mean)
        velocity = 0.5 * (plain.estimate_velocity(history) + plain.estimate_velocity(mirrored) * flip)
        torch.testing.assert_close(averaged.estimate_velocity(history), velocity)
    onnx_reference = pytest.importorskip("onnx.reference")
    session = onnx_reference.ReferenceEvaluator(str(tmp_path / "averaged" / "policy.onnx"))
    (onnx_actions,) = session.run(None, {"obs_history": history.numpy()})
    torch.testing.assert_close(torch.from_numpy(onnx_actions), mean, rtol=1e-4, atol=1e-5)


def test_mirror_averaging_needs_the_joint_names(tmp_path: Path) -> None:
    env = FakeA1Env()
    actor = make_runner(env, small_cfg(), None).alg.get_policy()
    spec = {k: v for k, v in env.policy_spec().items() if k != "joint_names"}
    with pytest.raises(ValueError, match="mirror_averaged needs the spec's joint_names"):
        export_policy(actor, spec, tmp_path, mirror_averaged=True)
