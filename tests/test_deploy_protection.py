"""The controller's own protection before anything reaches the A1's SDK: the power and joint-range faults
(damping, the log closed), gains and torque limits the wire cannot carry refused when the policy loads,
the operator's command held to the trained ranges, a foreign or unroutable ``robot_interface`` answered
in one line, the feet's sensors logged as raw counts."""

from __future__ import annotations

import errno
import json
import shutil
import socket
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from legged_thermal.cli import run_main
from legged_thermal.config import build
from legged_thermal.deploy import safety, transport
from legged_thermal.deploy.commands import ClampedCommand, CommandRanges, FixedCommand
from legged_thermal.deploy.config import DeployConfig
from legged_thermal.deploy.emulated_robot import POS_STOP
from legged_thermal.deploy.observation import RobotState
from legged_thermal.deploy.session import connect_emulator, run_policy
from legged_thermal.errors import InputError
from legged_thermal.resources import shipped_policy
from legged_thermal.telemetry import read_mcap

POLICY = shipped_policy("a1_thermal")
SPEC = json.loads(POLICY.with_name("policy.json").read_text())
FAST = [
    "lowlevel_hz=100.0",
    "emulator.lockstep=true",
    "safety.stand_s=1.0",
    "safety.hold_s=0.2",
    "safety.damping_s=0.1",
    "safety.connect_timeout_s=0.2",
]
STAND = np.array([0.0, 0.8, -1.5] * 4)


def fast_config(*overrides: str) -> DeployConfig:
    return build(DeployConfig, [], [*FAST, *overrides])


def damped(robot: object) -> bool:
    command = robot._applied
    return command is not None and (command.kp == 0.0).all() and (command.q >= POS_STOP).all()


def state(**values: np.ndarray) -> RobotState:
    base = {
        "quaternion_wxyz": np.array([1.0, 0.0, 0.0, 0.0]),
        "gyroscope": np.zeros(3),
        "joint_pos": STAND,
        "joint_vel": np.zeros(12),
        "joint_torque": np.zeros(12),
        "motor_temperature": np.full(12, 40.0),
        "tick": 1,
    }
    return RobotState(**{**base, **values})


def policy_dir(tmp_path: Path, **changes: object) -> Path:
    """A copy of the shipped a1_thermal policy with ``changes`` to its policy.json."""
    shutil.copy(POLICY, tmp_path / "policy.pt")
    (tmp_path / "policy.json").write_text(json.dumps({**SPEC, **changes}))
    return tmp_path


# ------------------------------------------------------------------------------------------ faults


def test_power_and_joint_range_faults() -> None:
    monitor = safety.SafetyMonitor(safety.SafetyConfig(), control_period_s=0.02, t_max_C=60.0)
    tau, dq = np.zeros(12), np.zeros(12)
    tau[:9], dq[:9] = 20.0, -5.0  # 9 x |20 x -5| = 900 W: at the limit, not past it
    assert safety.motor_power(state(joint_torque=tau, joint_vel=dq)) == pytest.approx(900.0)
    assert monitor.check_state(state(joint_torque=tau, joint_vel=dq), 0.0) is None
    tau[9] = -1.0
    dq[9] = 0.5
    assert monitor.check_state(state(joint_torque=tau, joint_vel=dq), 0.0) == safety.POWER
    q = STAND.copy()
    q[2] = -0.916298 + 0.19  # the calf within the margin past its range's upper end
    assert monitor.check_state(state(joint_pos=q), 0.0) is None
    q[2] = -0.916298 + 0.21
    assert monitor.check_state(state(joint_pos=q), 0.0) == safety.JOINT_RANGE
    q = STAND.copy()
    q[4] = -1.0472 - 0.25  # FL thigh below its range
    assert monitor.check_state(state(joint_pos=q), 0.0) == safety.JOINT_RANGE


def run_with_log(config: DeployConfig, mcap: Path, *, on_phase=None):
    connection = connect_emulator(config, SPEC)
    box = {"robot": connection.robot}
    try:
        report = run_policy(
            connection,
            POLICY,
            config,
            command=np.array([0.5, 0.0, 0.0]),
            seconds=1.0,
            mcap=mcap,
            on_phase=(lambda phase: on_phase(phase, box["robot"])) if on_phase else None,
        )
    finally:
        connection.close()
    return report, connection.robot


def last_event(mcap: Path) -> dict:
    return read_mcap(mcap, topics=["/deploy/event"])["/deploy/event"][-1][1]  # raises if not closed


def test_power_fault_ends_in_damping_with_the_log_closed(tmp_path: Path) -> None:
    report, robot = run_with_log(fast_config("safety.max_power_W=5.0"), tmp_path / "p.mcap")
    assert report.reason == safety.POWER and report.phase == "damping" and damped(robot)
    assert last_event(tmp_path / "p.mcap") == {"phase": "damping", "reason": safety.POWER}


def test_joint_past_its_range_ends_in_damping_with_the_log_closed(tmp_path: Path) -> None:
    import torch

    def bend_a_calf(phase: str, robot: object) -> None:
        if phase == "policy":  # the FR calf bent 0.5 rad past its range's end (a broken stop, a sensor)
            pose = torch.from_numpy(STAND).float()[None]
            pose[0, 2] = -0.916298 + 0.5
            one = torch.ones(1, dtype=torch.bool)
            robot.sim.reset_envs(one, pose, torch.zeros(1, 12), base_pos=torch.tensor([[0.0, 0.0, 0.35]]))

    report, robot = run_with_log(fast_config(), tmp_path / "j.mcap", on_phase=bend_a_calf)
    assert report.reason == safety.JOINT_RANGE and report.policy_periods < 5 and damped(robot)
    assert last_event(tmp_path / "j.mcap") == {"phase": "damping", "reason": safety.JOINT_RANGE}


def test_transport_calls_none_of_the_sdks_exiting_checks() -> None:
    from legged_thermal.deploy import emulator

    class Exiting(emulator.Safety):
        def PowerProtect(self, *args: object) -> None:
            raise AssertionError("PowerProtect called")

        def PositionProtect(self, *args: object) -> None:
            raise AssertionError("PositionProtect called")

    sdk = types.SimpleNamespace(**{name: getattr(emulator, name) for name in dir(emulator)})
    sdk.Safety = Exiting
    link = transport.RobotLink(sdk, robot_ip="127.0.0.1")
    link.send(safety.damping_command(3.0))
    assert link.cmd.levelFlag == emulator.LOWLEVEL


# ------------------------------------------------------------------------------------------ gains


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"kp": 2000.0}, "kp = 2000: the SDK sends Kp x 32 as an int16, so Kp must be in [0, 1024)"),
        ({"kd": 2048.0}, "kd = 2048: the SDK sends Kd x 16 as an int16"),
        ({"torque_limit_Nm": 500.0}, "torque_limit_Nm = 500: expected > 0 and at most the A1 motors' 33.5"),
        ({"torque_limit_Nm": 40.0}, "torque_limit_Nm = 40"),
    ],
)
def test_gains_the_wire_cannot_carry_are_refused_in_one_line(
    changes: dict, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from legged_thermal.deploy.__main__ import main

    folder = policy_dir(tmp_path, **changes)
    code = run_main(lambda: main(["--policy", str(folder), "--robot", "sim", *[f"--set={s}" for s in FAST]]))
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if ": error: " in line]
    assert code == 2 and len(errors) == 1 and needle in errors[0], err
    assert "Traceback" not in "\n".join(err)


def test_refused_gains_leave_the_robot_damped(tmp_path: Path) -> None:
    config = fast_config()
    connection = connect_emulator(config, SPEC)
    try:
        with pytest.raises(InputError, match="kp = 2000"):
            run_policy(connection, policy_dir(tmp_path, kp=2000.0), config, command=np.zeros(3))
    finally:
        connection.close()
    assert damped(connection.robot) and connection.robot.sim_steps < 30  # damping commands only


def test_safety_gains_past_the_wire_are_config_errors() -> None:
    from legged_thermal.config import ConfigError

    with pytest.raises(ConfigError, match="stand_kp"):
        build(DeployConfig, [], ["safety.stand_kp=1500.0"])
    safety.check_gains(kp=20.0, kd=0.5, torque_limit_Nm=33.5, config=safety.SafetyConfig())
    with pytest.raises(InputError, match=r"^policy.json kd = -0.5: .* must be in \[0, 2048\)"):
        safety.check_gains(kp=20.0, kd=-0.5, torque_limit_Nm=33.5, config=safety.SafetyConfig())


# ------------------------------------------------------------------------------------------ commands


def test_command_ranges_from_policy_json_and_from_the_package() -> None:
    ranges = {"lin_vel_x": [-0.4, 0.8], "lin_vel_y": [-0.2, 0.2], "ang_vel_yaw": [-0.5, 0.5]}
    limits, note = CommandRanges.from_policy({**SPEC, "command_ranges": ranges})
    assert note is None and list(limits.high) == [0.8, 0.2, 0.5]
    limits, note = CommandRanges.from_policy(SPEC)  # the shipped file: the ranges it was trained on
    assert note is None and list(limits.low) == [-0.5, -0.3, -0.6] and list(limits.high) == [1.2, 0.3, 0.6]
    older = {k: v for k, v in SPEC.items() if k != "command_ranges"}
    limits, note = CommandRanges.from_policy(older, "p/policy.json")  # an older file has none
    assert note.startswith("p/policy.json has no command_ranges: the command is held to task a1_thermal's")
    assert list(limits.low) == [-0.5, -0.3, -0.6] and list(limits.high) == [1.2, 0.3, 0.6]
    with pytest.raises(InputError, match="command_ranges"):
        CommandRanges.from_policy({**SPEC, "command_ranges": {"lin_vel_x": [1.0, -1.0]}})


def test_clamp_is_said_once_before_the_robot_moves() -> None:
    limits, _ = CommandRanges.from_policy(SPEC)
    said: list[str] = []
    commands = ClampedCommand(
        FixedCommand(np.array([5.0, 0.0, 0.0])), limits, np.array([5.0, 0, 0]), say=said.append
    )
    assert len(said) == 1 and "clamped to (1.2, 0, 0)" in said[0]  # at construction: before any read
    logged: list[str] = []
    commands.attach_log(logged.append)
    assert [list(commands.read()) for _ in range(3)] == [[1.2, 0.0, 0.0]] * 3
    assert len(said) == 1 and logged == said


def test_command_line_clamps_the_command_and_logs_raw_foot_counts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from legged_thermal.deploy.__main__ import main
    from legged_thermal.telemetry import load_robot_log

    mcap = tmp_path / "c.mcap"
    argv = ["--policy", "a1_thermal", "--robot", "sim", "--seconds", "0.2", "--mcap", str(mcap)]
    assert main([*argv, "--command", "5", "0", "0", *[f"--set={s}" for s in FAST]]) == 0
    err = capsys.readouterr().err
    clamps = [line for line in err.splitlines() if "clamped to" in line]
    assert len(clamps) == 1 and ": warning: command (5, 0, 0) is outside" in clamps[0]
    assert "clamped to (1.2, 0, 0)" in clamps[0]
    assert not any("has no command_ranges" in line for line in err.splitlines())  # the shipped file has them
    np.testing.assert_allclose(load_robot_log(mcap)["command"][:, 0], 1.2)
    events = read_mcap(mcap, topics=["/deploy/event"])["/deploy/event"]
    assert [m["phase"] for _, m in events][:2] == ["command", "connect"] and "clamped" in events[0][1][
        "reason"
    ]
    status = read_mcap(mcap, topics=["/deploy/status"])["/deploy/status"]
    raw = [message["foot_force_raw_FR"] for _, message in status]
    assert len(raw) == 10 and all(float(v).is_integer() for v in raw)  # the SDK's int16 counts
    assert np.isnan(load_robot_log(mcap)["foot_contact_force"]).all()  # no newtons claimed


def test_export_writes_the_trained_command_ranges(tmp_path: Path) -> None:
    from learning_fakes import FakeEnv, small_cfg

    from legged_thermal.envs.tasks import command_ranges
    from legged_thermal.learning.export import export_policy
    from legged_thermal.learning.runner import make_runner

    env = FakeEnv()
    actor = make_runner(env, small_cfg(), None).alg.get_policy()
    given = {"lin_vel_x": [-0.2, 0.9], "lin_vel_y": [-0.1, 0.1], "ang_vel_yaw": [-0.3, 0.3]}
    export_policy(actor, env.policy_spec(), tmp_path / "given", command_ranges=given)
    assert json.loads((tmp_path / "given" / "policy.json").read_text())["command_ranges"] == given
    export_policy(actor, {**env.policy_spec(), "task": "a1_baseline"}, tmp_path / "task")
    written = json.loads((tmp_path / "task" / "policy.json").read_text())["command_ranges"]
    assert (
        written
        == command_ranges("a1_baseline")
        == {
            "lin_vel_x": [-0.5, 1.2],
            "lin_vel_y": [-0.3, 0.3],
            "ang_vel_yaw": [-0.6, 0.6],
        }
    )


# ------------------------------------------------------------------------------------------ the SDK module


def test_foreign_robot_interface_is_named_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from legged_thermal.deploy.__main__ import main

    (tmp_path / "robot_interface.py").write_text(
        "class RobotInterface:\n    def send_command(self, command):\n        pass\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "robot_interface", raising=False)
    try:
        code = run_main(lambda: main(["--policy", "a1_thermal", "--robot", "a1"]))
    finally:
        sys.modules.pop("robot_interface", None)  # the foreign module, imported here
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "motion_imitation's wrapper (RobotInterface.send_command)" in err[0]
    assert str(tmp_path / "robot_interface.py") in err[0]


def test_no_route_to_the_robot_is_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from legged_thermal.deploy import emulator
    from legged_thermal.deploy.__main__ import main

    transport.check_route("127.0.0.1", 8007)  # the loopback: a route; nothing is sent
    monkeypatch.setitem(sys.modules, "robot_interface", emulator)  # the SDK's names

    def unreachable(self: socket.socket, address: object) -> None:
        raise OSError(errno.ENETUNREACH, "Network is unreachable")

    monkeypatch.setattr(socket.socket, "connect", unreachable)
    code = run_main(lambda: main(["--policy", "a1_thermal", "--robot", "a1"]))
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "no route to the robot at 192.168.123.10:8007 (ENETUNREACH)" in err[0]


def test_udp_without_the_address_constructor_refuses_another_address() -> None:
    from legged_thermal.deploy import emulator

    class FixedUdp(emulator.UDP):
        def __init__(self, level: int) -> None:
            super().__init__(level)

    sdk = types.SimpleNamespace(**{name: getattr(emulator, name) for name in dir(emulator)})
    sdk.UDP = FixedUdp
    with pytest.raises(InputError, match=r"binds only UDP\(level\).*127\.0\.0\.1:8007"):
        transport.RobotLink(sdk, robot_ip="127.0.0.1")
    transport.RobotLink(sdk, robot_ip="192.168.123.10")  # v3.3's fixed address: fine
