"""The controller through unitree_legged_sdk v3.3.1's own library (the module of scripts/build_a1_sdk.sh on
PYTHONPATH) against the wire-level emulated A1 on 127.0.0.1; skipped, with the reason, without the module."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from legged_thermal.deploy import safety
from legged_thermal.deploy.wire import WireCommand, WireState

EMULATOR_PORT, CONTROLLER_PORT = 18107, 18180
"""Loopback ports of these tests (not the A1's)."""
SERVE = [sys.executable, "-m", "legged_thermal.deploy.wire_emulator", "--policy", "a1_thermal"]
DRIVE = [sys.executable, "-m", "legged_thermal.deploy", "--policy", "a1_thermal", "--robot", "a1"]


def sdk_module() -> object:
    try:
        import robot_interface
    except ImportError:
        pytest.skip("robot_interface is not importable: build it with scripts/build_a1_sdk.sh")
    if getattr(robot_interface, "SDK_VERSION", None) != "v3.3.1":
        pytest.skip("robot_interface is not scripts/build_a1_sdk.sh's v3.3.1 build")
    return robot_interface


def test_server_answers_commands_with_states() -> None:
    """The server alone, over real sockets on 127.0.0.1: a command in, states back to its sender."""
    import socket

    from legged_thermal.deploy.wire_emulator import WireEmulator

    class Robot:  # the part of EmulatedA1 the server uses
        import threading

        def __init__(self) -> None:
            self.lock = self.threading.Lock()
            self.commands: list = []

        def send_command(self, command: object) -> None:
            self.commands.append(command)

        def receive_state(self) -> object:
            from legged_thermal.deploy.emulated_robot import State

            z = np.zeros(12)
            return State(np.array([1.0, 0, 0, 0]), np.zeros(3), z, z, z, np.full(12, 30), np.zeros(4), 7)

    robot = Robot()
    server = WireEmulator(robot, port=EMULATOR_PORT)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", CONTROLLER_PORT))
    client.settimeout(1.0)
    try:
        command = WireCommand()
        command.kp[:12] = 20.0
        client.sendto(command.encode(), ("127.0.0.1", EMULATOR_PORT))
        client.sendto(b"not a datagram", ("127.0.0.1", EMULATOR_PORT))
        time.sleep(0.05)
        server.step()
        state = WireState.decode(client.recvfrom(2048)[0])
    finally:
        server.close()
        client.close()
    assert len(robot.commands) == 1 and (robot.commands[0].kp == 20.0).all() and server.rejected == 1
    assert state.tick == 7 and (state.temperature == 30).all()


def test_controller_through_the_sdk_against_the_wire_emulator(tmp_path: Path) -> None:
    sdk_module()
    from legged_thermal.telemetry import read_mcap

    emulator = subprocess.Popen(
        [*SERVE, "--port", str(EMULATOR_PORT), "--seconds", "60", "--set", "emulator.start_pose='standing'"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert "emulated A1 on 127.0.0.1" in emulator.stdout.readline()
        mcap = tmp_path / "wire.mcap"
        settings = [
            "network.robot_ip='127.0.0.1'",
            f"network.robot_port={EMULATOR_PORT}",
            f"network.local_port={CONTROLLER_PORT}",
            "safety.stand_s=1.0",
            "safety.hold_s=0.5",
            "safety.damping_s=0.2",
            "safety.stale_periods=10.0",  # two Python processes on a shared CPU
        ]
        controller = subprocess.run(
            [*DRIVE, "--seconds", "2", "--command", "0.5", "0", "0", "--json", "--mcap", str(mcap)]
            + [f"--set={s}" for s in settings],
            capture_output=True,
            text=True,
            timeout=120,
        )
        # the library prints its own lines ("UDP Initialized.", "Closing UDP.") on stdout
        result = json.loads([line for line in controller.stdout.splitlines() if line.startswith("{")][-1])
    finally:
        emulator.terminate()
        emulator.wait(timeout=30)
    assert result["reason"] == safety.END and result["policy_periods"] == 100, controller.stderr
    events = read_mcap(mcap, topics=["/deploy/event"])["/deploy/event"]
    assert [m["phase"] for _, m in events] == ["connect", "stand", "policy", "damping"]
