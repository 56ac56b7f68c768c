"""Both simulator backends satisfy ``SimBackend``: every member, with compatible signatures and shapes."""

from __future__ import annotations

import inspect
import subprocess
import sys

import pytest
import torch

from legged_thermal.sim import BACKENDS, A1Sim, MujocoA1Sim, SimConfig, make_sim
from legged_thermal.sim.backend import SimBackend
from legged_thermal.sim.terrain import HeightfieldTerrain

N = 2
PROTOCOL_TYPES = {
    "SimConfig": SimConfig,
    "torch.device": torch.device,
    "int": int,
    "list[str]": list,
    "torch.Tensor": torch.Tensor,
    "HeightfieldTerrain | None": (HeightfieldTerrain, type(None)),
}
"""The type each annotation of ``SimBackend`` names."""
SHAPES = {
    "default_joint_pos": (12,), "joint_limits": (12, 2), "env_origins": (N, 3), "joint_pos": (N, 12),
    "joint_vel": (N, 12), "joint_torque": (N, 12), "torque_rms": (N, 12), "base_pos": (N, 3),
    "base_quat": (N, 4), "base_lin_vel_w": (N, 3), "base_ang_vel_w": (N, 3), "base_lin_vel_b": (N, 3),
    "base_ang_vel_b": (N, 3), "projected_gravity_b": (N, 3), "foot_pos_w": (N, 4, 3),
    "foot_vel_w": (N, 4, 3), "body_pos_w": (N, 13, 3), "body_quat_w": (N, 13, 4),
    "foot_contact_force": (N, 4, 3), "trunk_contact_force": (N, 3), "thigh_contact_force": (N, 4, 3),
    "base_height": (N,), "foot_contact": (N, 4), "trunk_contact": (N,), "thigh_contact": (N, 4),
    "total_mass": (N,), "external_force_w": (N, 3), "contact_overflow": (N,), "nonfinite": (N,),
}  # fmt: skip
"""The documented shape of every tensor member of ``SimBackend``, for N robots."""
BOOL_MEMBERS = {"foot_contact", "trunk_contact", "thigh_contact", "nonfinite"}
INT_MEMBERS = {"contact_overflow"}


def protocol_members() -> tuple[dict[str, str], dict[str, property], dict[str, inspect.Signature]]:
    """``SimBackend``'s annotated attributes (name -> annotation), properties and methods."""
    properties = {name: v for name, v in vars(SimBackend).items() if isinstance(v, property)}
    methods = {
        name: inspect.signature(v)
        for name, v in vars(SimBackend).items()
        if inspect.isfunction(v) and not name.startswith("_")
    }
    return dict(SimBackend.__annotations__), properties, methods


@pytest.fixture(scope="module", params=BACKENDS)
def sim(request: pytest.FixtureRequest) -> SimBackend:
    return make_sim(request.param, SimConfig(), N, "cpu", seed=0)


def test_protocol_lists_the_interface() -> None:
    attributes, properties, methods = protocol_members()
    assert {"joint_pos", "torque_rms", "foot_contact_force"} <= set(attributes)
    assert {"base_height", "foot_contact", "total_mass"} <= set(properties)
    assert {"step", "reset_envs", "set_payload", "set_action_delay", "terrain_height"} <= set(methods)
    assert set(attributes.values()) <= set(PROTOCOL_TYPES), "an annotation the test cannot check"
    tensors = {name for name, kind in attributes.items() if kind == "torch.Tensor"} | set(properties)
    assert tensors == set(SHAPES), "SHAPES and SimBackend disagree"


@pytest.mark.parametrize("cls", [A1Sim, MujocoA1Sim])
def test_methods_and_properties_match_the_protocol(cls: type) -> None:
    _, properties, methods = protocol_members()
    for name in properties:
        assert isinstance(inspect.getattr_static(cls, name, None), property), f"{cls.__name__}.{name}"
    for name, expected in methods.items():
        assert inspect.isfunction(inspect.getattr_static(cls, name, None)), f"{cls.__name__}.{name}"
        actual = inspect.signature(getattr(cls, name)).parameters
        for param in expected.parameters.values():
            assert param.name in actual, f"{cls.__name__}.{name} lacks {param.name}"
            got = actual[param.name]
            assert (got.kind, got.default) == (param.kind, param.default), f"{cls.__name__}.{name}({got})"
        extra = [p for p in actual.values() if p.name not in expected.parameters]
        assert all(p.default is not inspect.Parameter.empty for p in extra), f"{cls.__name__}.{name}"
        assert list(actual)[: len(expected.parameters)] == list(expected.parameters), "argument order"


def test_instances_have_every_attribute_with_its_type_and_shape(sim: SimBackend) -> None:
    attributes, _, _ = protocol_members()
    for name, kind in attributes.items():
        assert isinstance(getattr(sim, name), PROTOCOL_TYPES[kind]), name
    for name, shape in SHAPES.items():
        value = getattr(sim, name)
        dtype = torch.bool if name in BOOL_MEMBERS else torch.int32 if name in INT_MEMBERS else torch.float32
        assert (tuple(value.shape), value.dtype, value.device) == (shape, dtype, sim.device), name
    assert sim.num_envs == N and len(sim.joint_names) == 12 and len(sim.body_names) == 13
    assert sim.foot_names == ["FR_foot", "FL_foot", "RR_foot", "RL_foot"]
    assert sim.terrain_height(torch.zeros(N, 5, 2)).shape == (N, 5)


def test_make_sim_rejects_an_unknown_backend_and_mujoco_off_the_cpu() -> None:
    with pytest.raises(ValueError, match=r"unknown backend 'physx'; expected one of newton, mujoco"):
        make_sim("physx", SimConfig(), N, "cpu", seed=0)
    with pytest.raises(ValueError, match=r"mujoco backend runs on the CPU only, got device 'cuda'"):
        make_sim("mujoco", SimConfig(), N, "cuda", seed=0)


def test_the_package_and_the_robot_facts_import_light() -> None:
    code = (
        "import sys, legged_thermal.sim, legged_thermal.sim.robot, legged_thermal.sim.backend\n"
        "print([m for m in ('torch', 'warp', 'newton', 'mujoco') if m in sys.modules])\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.stdout.strip() == "[]", result.stdout + result.stderr
