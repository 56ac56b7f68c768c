"""The controller end to end against the emulated A1 in lock-step: the stand-up, each way into damping mode,
bad input that leaves the robot damped, the network's faults, the MCAP log and the command line."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from legged_thermal.cli import run_main
from legged_thermal.config import build
from legged_thermal.deploy import safety
from legged_thermal.deploy.config import DeployConfig
from legged_thermal.deploy.emulated_robot import POS_STOP, NetworkFaults, _Link
from legged_thermal.deploy.session import connect_emulator, run_policy
from legged_thermal.errors import InputError
from legged_thermal.resources import shipped_policy
from legged_thermal.thermal.governor import RestConfig

POLICY = shipped_policy("a1_thermal")
SPEC = json.loads(POLICY.with_name("policy.json").read_text())
FAST = [
    "lowlevel_hz=100.0",  # two ticks per control period: the tests run in seconds
    "emulator.lockstep=true",
    "safety.stand_s=1.0",
    "safety.hold_s=0.2",
    "safety.damping_s=0.1",
    "safety.connect_timeout_s=0.2",
]


def fast_config(*overrides: str) -> DeployConfig:
    return build(DeployConfig, [], [*FAST, *overrides])


def damped(robot: object) -> bool:
    """The emulated motors' command in force is damping mode."""
    command = robot._applied
    return command is not None and (command.kp == 0.0).all() and (command.q >= POS_STOP).all()


def run(config: DeployConfig, *, seconds: float = 0.5, policy: Path = POLICY, on_phase=None, **kwargs):
    """(report, robot) of a run on a new emulated robot; the robot is left served until the end."""
    connection = connect_emulator(config, SPEC)
    try:
        report = run_policy(
            connection,
            policy,
            config,
            command=np.array([0.5, 0.0, 0.0]),
            seconds=seconds,
            on_phase=on_phase,
            **kwargs,
        )
    finally:
        connection.close()
    return report, connection.robot


def test_stand_up_then_policy_then_damping() -> None:
    seen = {}
    config = fast_config()

    def on_phase(phase: str) -> None:
        seen[phase] = (robot_box[0].sim.joint_pos[0].numpy().copy(), float(robot_box[0].sim.base_height[0]))

    robot_box: list = []
    connection = connect_emulator(config, SPEC)
    robot_box.append(connection.robot)
    lying = connection.robot.sim.joint_pos[0].numpy().copy()
    try:
        report = run_policy(connection, POLICY, config, command=np.zeros(3), seconds=0.5, on_phase=on_phase)
    finally:
        connection.close()
    assert report.reason == safety.END and report.policy_periods == 25
    default = np.asarray(SPEC["default_joint_pos"])
    assert np.abs(lying - default).max() > 0.8  # it started folded up on the ground
    pose, height = seen["policy"]
    assert np.abs(pose - default).max() < 0.15 and height > 0.25  # stood up before the policy started
    assert damped(connection.robot)


@pytest.mark.parametrize(
    ("fault", "setup"),
    [
        (safety.FALL, "push"),
        (safety.STALE_STATE, "silence"),
        (safety.POLICY_STALLED, "slow_policy"),
        (safety.INTERRUPT, "ctrl_c"),
    ],
)
def test_each_fault_ends_in_damping(fault: str, setup: str, monkeypatch: pytest.MonkeyPatch) -> None:
    import torch

    from legged_thermal.deploy import commands, inference

    # The shoved shipped policy fights hard enough to trip the power or joint-speed limit first (damping too,
    # their own tests), and may stay up while it slides: both limits lifted and a fall read at 10 degrees of
    # tilt here, so that the case is the fall's.
    lifted = ("safety.max_power_W=100000.0", "safety.max_joint_speed=1000.0", "safety.max_tilt_deg=10.0")
    config = fast_config(*lifted) if setup == "push" else fast_config()
    box: list = []

    def on_phase(phase: str) -> None:
        robot = box[0]
        if phase == "policy" and setup == "push":
            robot.sim.set_external_force(torch.ones(1, dtype=torch.bool), torch.tensor([[0.0, 600.0, 0.0]]))
        if phase == "policy" and setup == "silence":
            robot.answers = False

    if setup == "slow_policy":  # the robot moves on while the policy thinks: 60 ms, three periods
        load = inference.load_policy_function

        def slow_loader(*args):
            function = load(*args)
            return lambda obs: (box[0].advance(0.06), function(obs))[1]

        monkeypatch.setattr(inference, "load_policy_function", slow_loader)
    if setup == "ctrl_c":
        calls = []

        def interrupting_read(self):
            calls.append(1)
            if len(calls) == 5:
                raise KeyboardInterrupt
            return self.command

        monkeypatch.setattr(commands.FixedCommand, "read", interrupting_read)
    connection = connect_emulator(config, SPEC)
    box.append(connection.robot)
    try:
        report = run_policy(connection, POLICY, config, command=np.zeros(3), seconds=3.0, on_phase=on_phase)
    finally:
        connection.close()
    assert report.reason == fault and report.phase == "damping"
    assert report.policy_periods < 150
    assert damped(connection.robot)


def test_hot_motor_stops_the_stand_up() -> None:
    report, robot = run(fast_config("emulator.init_temp=58.5"))
    assert report.reason == safety.OVERHEAT and report.policy_periods == 0 and damped(robot)


def test_robot_that_does_not_answer() -> None:
    config = fast_config()
    connection = connect_emulator(config, SPEC, answers=False)
    try:
        with pytest.raises(InputError, match=r"did not answer within 0\.2 s"):
            run_policy(connection, POLICY, config, command=np.zeros(3))
    finally:
        connection.close()
    assert damped(connection.robot)


@pytest.mark.parametrize("broken", ["missing", "mismatched"])
def test_bad_policy_json_leaves_the_robot_damped(broken: str, tmp_path: Path) -> None:
    shutil.copy(POLICY, tmp_path / "policy.pt")
    if broken == "mismatched":
        spec = dict(SPEC, obs_scale=SPEC["obs_scale"][:50])
        (tmp_path / "policy.json").write_text(json.dumps(spec))
    config = fast_config()
    connection = connect_emulator(config, SPEC)
    try:
        with pytest.raises((InputError, FileNotFoundError), match=r"policy\.json"):
            run_policy(connection, tmp_path, config, command=np.zeros(3))
    finally:
        connection.close()
    assert damped(connection.robot)


def test_command_line_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from legged_thermal.deploy.__main__ import main

    shutil.copy(POLICY, tmp_path / "policy.pt")
    code = run_main(
        lambda: main(["--policy", str(tmp_path), "--robot", "sim", *[f"--set={s}" for s in FAST]])
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "policy.json is missing" in err
    code = run_main(lambda: main(["--policy", "a1_thermal", "--robot", "a1"]))
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "robot_interface is not importable" in err


def test_command_line_run_and_its_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from legged_thermal.deploy.__main__ import main
    from legged_thermal.telemetry import load_robot_log, read_mcap

    mcap = tmp_path / "run.mcap"
    argv = ["--policy", "a1_thermal", "--robot", "sim", "--seconds", "0.4", "--json", "--mcap", str(mcap)]
    assert main([*argv, *[f"--set={s}" for s in FAST], "--latency-ms", "10", "--loss", "0.05"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["reason"] == safety.END and result["policy_periods"] == 20
    log = load_robot_log(mcap)
    assert log["joint_pos"].shape == (20, 12) and list(log["joint_names"]) == SPEC["joint_names"]
    assert np.isnan(log["base_pos"]).all() and (log["motor_temperature"] >= 35.0).all()
    events = [message["phase"] for _, message in read_mcap(mcap, topics=["/deploy/event"])["/deploy/event"]]
    assert events == ["connect", "stand", "policy", "damping"]


def test_network_link_delays_and_loses() -> None:
    rng = np.random.default_rng(0)
    link = _Link(NetworkFaults(latency_s=0.02), rng)
    link.put(0.0, "a")
    link.put(0.001, "b")
    assert link.latest(0.0199) is None and link.latest(0.0215) == "b"  # the newest arrived, "a" dropped
    lossy = _Link(NetworkFaults(loss=0.25), rng)
    arrived = 0
    for k in range(4000):
        lossy.put(float(k), k)
        arrived += lossy.latest(float(k)) is not None
    assert 0.72 < arrived / 4000 < 0.78


def test_real_time_with_latency_and_losses() -> None:
    config = build(
        DeployConfig,
        [],
        [
            *FAST[:1],
            *FAST[2:],
            "emulator.latency_ms=20.0",
            "emulator.loss=0.05",
            "emulator.start_pose='standing'",
            "safety.stale_periods=25.0",  # a test beside others on a busy CPU: the real-time thread path only
        ],
    )
    report, robot = run(config, seconds=1.0)
    assert report.reason == safety.END and report.policy_periods == 50 and damped(robot)
    assert 15.0 < report.timing()["period_median_ms"] < 30.0  # the wall clock's 50 Hz


def test_governor_hook_scales_the_command(tmp_path: Path) -> None:
    from legged_thermal.telemetry import load_robot_log

    class HalfSpeed:
        rest = RestConfig()
        lying = False

        def __init__(self) -> None:
            self.calls: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

        def update(
            self, motor_temperature_C: np.ndarray, tau_rms_Nm: np.ndarray, joint_speed: np.ndarray
        ) -> float:
            self.calls.append((motor_temperature_C, tau_rms_Nm, joint_speed))
            return 0.5

    governor = HalfSpeed()
    report, _ = run(fast_config(), seconds=0.2, governor=governor, mcap=tmp_path / "g.mcap")
    assert report.reason == safety.END and report.policy_periods == 10
    stand = round((1.0 + 0.2) / 0.02)  # FAST's stand-up and hold, governed too
    assert len(governor.calls) == stand + 10
    temperature, tau, speed = governor.calls[-1]
    assert temperature.shape == tau.shape == speed.shape == (12,) and (temperature >= 35.0).all()
    assert 1.0 < tau.max() < 33.5 and (speed >= 0.0).all()  # walking: N m of RMS torque, from tauEst
    np.testing.assert_allclose(load_robot_log(tmp_path / "g.mcap")["command"][:, 0], 0.25)


def test_governor_rest_lies_down_damps_and_stands_up_again() -> None:
    """A governor that lies the robot down for 1 s after 0.2 s of walking: the controller lies it down,
    damps, stands it up again and walks on; the rest counts towards the run's time."""

    class RestOnce:
        rest = RestConfig(lie_s=0.4)

        def __init__(self) -> None:
            self.periods = 0

        @property
        def lying(self) -> bool:
            return 70 <= self.periods < 70 + 20 + 50  # after the stand-up (60) and 0.2 s of walking

        def update(
            self, motor_temperature_C: np.ndarray, tau_rms_Nm: np.ndarray, joint_speed: np.ndarray
        ) -> float:
            self.periods += 1
            return 1.0

    phases: list[str] = []
    heights: list[float] = []
    governor = RestOnce()

    def on_phase(phase: str) -> None:
        phases.append(phase)
        heights.append(float(robot_of["robot"].sim.base_height[0]) if robot_of else math.nan)

    robot_of: dict = {}
    connection = connect_emulator(fast_config(), SPEC)
    robot_of["robot"] = connection.robot
    try:
        report = run_policy(
            connection,
            POLICY,
            fast_config(),
            command=np.array([0.5, 0.0, 0.0]),
            seconds=3.0,
            governor=governor,
            on_phase=on_phase,
        )
    finally:
        connection.close()
    assert phases == ["connect", "stand", "policy", "rest", "stand", "policy", "damping"]
    assert report.reason == safety.END and report.rests == 1
    lie_and_damp = 20 + 50 - 1  # the period that saw "lying" first was a policy period's check
    assert report.rest_periods == pytest.approx(lie_and_damp + 60, abs=2)
    assert report.policy_periods + report.rest_periods == 150
    assert heights[4] < 0.12  # on its belly when it starts to stand up
    assert heights[5] > 0.2  # up again when the policy takes over
