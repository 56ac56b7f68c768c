"""One controller run put together, for the command line (:mod:`legged_thermal.deploy.__main__`) and the
emulator's measurements (:mod:`legged_thermal.deploy.evaluate`): the robot's link and clock, the policy,
and the rule that every way out leaves the robot in damping mode."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from legged_thermal.cli import BAD_INPUT_ERRORS
from legged_thermal.deploy.config import DeployConfig
from legged_thermal.deploy.controller import Controller, LockStepClock, RealTimeClock, RunReport, hold_damping
from legged_thermal.deploy.transport import RobotLink
from legged_thermal.errors import InputError


@dataclass
class RobotConnection:
    """The link to a robot, its clock and, for ``--robot sim``, the emulated robot."""

    link: RobotLink
    clock: Any
    robot: Any = None
    """The :class:`~legged_thermal.deploy.emulated_robot.EmulatedA1`, or None on the A1."""
    switch_interval: float | None = None
    """The interpreter's thread switch interval to restore on :meth:`close` [s]; None: unchanged."""

    def close(self) -> None:
        if self.robot is not None:
            from legged_thermal.deploy import emulator

            self.robot.stop()
            emulator.unserve()
        if self.switch_interval is not None:
            sys.setswitchinterval(self.switch_interval)


def connect_a1(config: DeployConfig) -> RobotConnection:
    """The A1 through the SDK's ``robot_interface``: :class:`SdkMissingError` without it or for another
    SDK's module, :class:`NoRouteError` for an address this computer cannot reach."""
    from legged_thermal.deploy.transport import check_route, import_sdk

    sdk, net = import_sdk(), config.network
    check_route(net.robot_ip, net.robot_port)
    link = RobotLink(sdk, robot_ip=net.robot_ip, robot_port=net.robot_port, local_port=net.local_port)
    return RobotConnection(link, RealTimeClock())


def connect_emulator(
    config: DeployConfig, raw_spec: dict[str, Any], *, answers: bool = True, minutes: float = 30.0
) -> RobotConnection:
    """An :class:`~legged_thermal.deploy.emulated_robot.EmulatedA1` served at the A1's address and linked
    through the emulator's ``robot_interface``; lock-step or real time as ``config.emulator`` says.

    Args:
        config: The settings (``emulator.*`` for the robot and its network).
        raw_spec: ``policy.json`` (its physics step and torque limit; ``{}``: the task's defaults).
        answers: False: a robot that never sends its state.
        minutes: Length of the endurance tally (:meth:`EmulatedA1.start_tally`) [min].
    """
    from legged_thermal.deploy import emulator
    from legged_thermal.deploy.emulated_robot import EmulatedA1, NetworkFaults
    from legged_thermal.scenario.config import Scenario

    e = config.emulator
    scenario = Scenario(
        minutes=minutes,
        payload=e.payload,
        ambient=e.ambient,
        init_temp=e.init_temp,
        num_envs=1,
        seed=e.seed,
        backend="mujoco",
        robot=e.model,
    )
    faults = NetworkFaults(latency_s=e.latency_ms * 1e-3, jitter_s=e.jitter_ms * 1e-3, loss=e.loss)
    robot = EmulatedA1(
        raw_spec, scenario, faults=faults, start_pose=e.start_pose, noise=e.noise, answers=answers
    )
    emulator.serve(robot, lockstep_tick_s=1.0 / config.lowlevel_hz if e.lockstep else None)
    link = RobotLink(emulator, robot_ip=emulator.ROBOT_IP)
    if e.lockstep:
        return RobotConnection(link, LockStepClock(robot), robot)
    # The robot's thread and the controller share the interpreter: hand over within 0.5 ms (Python's
    # default is 5 ms, a quarter of a control period).
    connection = RobotConnection(link, RealTimeClock(), robot, switch_interval=sys.getswitchinterval())
    sys.setswitchinterval(5e-4)
    robot.start()
    return connection


def run_policy(
    connection: RobotConnection,
    policy_path: Path,
    config: DeployConfig,
    *,
    command: np.ndarray,
    command_source: str = "fixed",
    runtime: str = "torch",
    seconds: float | None = None,
    mcap: Path | None = None,
    governor: Any = None,
    on_phase: Any = None,
) -> RunReport:
    """Load the policy of ``policy_path`` and run it on the connected robot (:class:`Controller`).

    A policy or ``policy.json`` that cannot be run (gains or a torque limit the A1 cannot take included:
    :func:`~legged_thermal.deploy.safety.check_gains`), and a robot that does not answer, are
    :class:`~legged_thermal.errors.InputError`; either way the robot gets damping commands first. The
    command is held to the policy's trained ranges (:class:`~legged_thermal.deploy.commands.ClampedCommand`).
    """
    from legged_thermal.cli import warn
    from legged_thermal.deploy.commands import ClampedCommand, CommandRanges, make_command_source
    from legged_thermal.deploy.inference import load_policy_function
    from legged_thermal.deploy.observation import load_deploy_spec
    from legged_thermal.deploy.safety import NO_ROBOT, check_gains
    from legged_thermal.learning.export import read_policy_spec

    try:
        policy_pt, spec = load_deploy_spec(policy_path)
        source = str(policy_pt.with_name("policy.json"))
        check_gains(
            kp=spec.kp, kd=spec.kd, torque_limit_Nm=spec.torque_limit_Nm, config=config.safety, source=source
        )
        ranges, note = CommandRanges.from_policy(read_policy_spec(policy_pt)[1], source)
        if note is not None:
            warn(note)
        policy = load_policy_function(policy_pt, runtime, spec.obs_dim)
        commands = ClampedCommand(make_command_source(command_source, command), ranges, command, say=warn)
    except BAD_INPUT_ERRORS:
        hold_damping(connection.link, connection.clock, config)
        raise
    telemetry = None
    try:
        controller = Controller(
            connection.link,
            spec,
            policy,
            config,
            commands,
            connection.clock,
            governor=governor,
            on_phase=on_phase,
        )
        if mcap is not None:
            from legged_thermal.deploy.telemetry import DeployTelemetry
            from legged_thermal.provenance import run_info

            info = run_info("cpu", config.emulator.seed, policy=str(policy_pt))
            controller.telemetry = telemetry = DeployTelemetry(mcap, spec, info)
            commands.attach_log(lambda line: telemetry.log_event(connection.clock.now(), "command", line))
    except BAD_INPUT_ERRORS:
        commands.close()
        hold_damping(connection.link, connection.clock, config)
        raise
    try:
        report = controller.run(seconds)
    finally:
        commands.close()
        if telemetry is not None:
            telemetry.writer.close()
    if report.reason == NO_ROBOT:
        net = config.network
        raise InputError(
            f"the robot at {net.robot_ip}:{net.robot_port} did not answer within "
            f"{config.safety.connect_timeout_s:g} s: is it on, in low-level mode, and is this computer on "
            "192.168.123.x (docs/DEPLOY.md)?"
        )
    return report
