"""The emulated A1 on the wire: unitree_legged_sdk v3.3.1's low-level UDP datagrams served on the loopback
interface in front of :class:`~legged_thermal.deploy.emulated_robot.EmulatedA1` (MuJoCo, the thermal
network, the sensors' noise, the network's latency and losses), in real time.

    python -m legged_thermal.deploy.wire_emulator --policy a1_thermal --port 8007 --latency-ms 20 --loss 0.05
    python -m legged_thermal.deploy --policy a1_thermal --robot a1 --set network.robot_ip='127.0.0.1'

It listens on 127.0.0.1 only (``--port``, the A1's 8007 by default) and answers the address its command
datagrams come from. Each 610-byte command (:class:`~legged_thermal.deploy.wire.WireCommand`, its CRC
checked; a bad one is counted and dropped) becomes the robot's motor command; each new state the robot
sends goes back as a 771-byte datagram (:class:`~legged_thermal.deploy.wire.WireState`), ``footForce``
the emulated contact force rounded to whole newtons in place of the sensors' raw counts. The delays and
losses are the emulated robot's (``--latency-ms``, ``--jitter-ms``, ``--loss``, each way). Settings as the
controller's (``--set emulator.start_pose='standing'``).
"""

from __future__ import annotations

import argparse
import socket
import time
from typing import Any

LOOPBACK = "127.0.0.1"
STOOD_M = 0.25
"""Trunk height from which the robot counts as standing [m]."""
POLL_S = 0.0005
"""How often the server looks for datagrams and new states [s]."""


class WireEmulator:
    """An emulated robot served as datagrams on ``127.0.0.1:port``.

    Args:
        robot: A started (real-time) :class:`~legged_thermal.deploy.emulated_robot.EmulatedA1`.
        port: The UDP port to listen on.
    """

    def __init__(self, robot: Any, *, port: int = 8007) -> None:
        self.robot = robot
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOOPBACK, port))
        self.sock.setblocking(False)
        self.peer: tuple[str, int] | None = None
        self.commands = self.states = self.rejected = 0
        self.stood = False
        """The trunk has been above :data:`STOOD_M`."""
        self.fell = False
        """Once stood, the robot met the training's termination (trunk low or tilted, trunk or thigh on the
        ground) under position control (not sitting down in damping mode)."""
        self._position_control = False
        self.walked_m = 0.0
        """Path of the trunk in the plane while held, sampled ten times a second [m]."""
        self.displacement_m = 0.0
        """Distance in the plane from where the trunk first stood to where it was last held [m]."""
        self._stood_at: Any = None
        self._last_at: Any = None
        self._last_tick: int | None = None

    def step(self) -> None:
        """Take the datagrams that have arrived, and send the robot's newest state if there is a new one."""
        from legged_thermal.deploy.emulated_robot import Command
        from legged_thermal.deploy.wire import WireCommand, WireState

        while True:
            try:
                datagram, sender = self.sock.recvfrom(2048)
            except BlockingIOError:
                break
            try:
                wire = WireCommand.decode(datagram)
            except ValueError:
                self.rejected += 1
                continue
            if sender[0] != LOOPBACK:
                continue
            self.peer = sender
            self._position_control = bool((wire.kp[:12] > 0.0).any())
            command = Command(
                q=wire.q[:12], dq=wire.dq[:12], kp=wire.kp[:12], kd=wire.kd[:12], tau=wire.tau[:12]
            )
            with self.robot.lock:
                self.robot.send_command(command)
            self.commands += 1
        if self.peer is None:
            return
        with self.robot.lock:
            state = self.robot.receive_state()
        if state is None or state.tick == self._last_tick:
            return
        self._last_tick = state.tick
        wire_state = WireState(
            quaternion_wxyz=state.quaternion_wxyz,
            gyroscope=state.gyroscope,
            q=state.q,
            dq=state.dq,
            tau_est=state.tau,
            temperature=state.temperature,
            foot_force=state.foot_force,
            tick=state.tick,
        )
        self.sock.sendto(wire_state.encode(), self.peer)
        self.states += 1

    def run(self, seconds: float | None = None) -> None:
        """Serve until ``seconds`` have passed (None: until Ctrl-C)."""
        end = None if seconds is None else time.monotonic() + seconds
        next_check = 0.0
        try:
            while end is None or time.monotonic() < end:
                self.step()
                if self.commands and time.monotonic() > next_check:  # the ground truth, ten times a second
                    with self.robot.lock:
                        self.stood = self.stood or float(self.robot.sim.base_height[0]) > STOOD_M
                        held = self.stood and self._position_control
                        self.fell = self.fell or (held and self.robot.fallen())
                        self._track(held)
                    next_check = time.monotonic() + 0.1
                time.sleep(POLL_S)
        except KeyboardInterrupt:
            pass

    def _track(self, held: bool) -> None:
        import numpy as np

        position = self.robot.sim.base_pos[0, :2].numpy().astype(float)
        if self.stood and self._stood_at is None:
            self._stood_at = position
        if held and self._stood_at is not None:
            self.displacement_m = float(np.linalg.norm(position - self._stood_at))
            if self._last_at is not None:
                self.walked_m += float(np.linalg.norm(position - self._last_at))
        self._last_at = position if held else None

    def close(self) -> None:
        self.sock.close()


def main(argv: list[str] | None = None) -> int:
    from legged_thermal.cli import (
        POLICY_HELP,
        ArgumentParser,
        non_negative_float,
        policy_path,
        positive_float,
    )
    from legged_thermal.config import build
    from legged_thermal.deploy.config import DeployConfig
    from legged_thermal.deploy.session import connect_emulator
    from legged_thermal.learning.export import read_policy_spec

    p = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", help=POLICY_HELP + "; its task, physics step and torque limit make the robot")
    p.add_argument("--port", type=int, default=8007, help="UDP port on 127.0.0.1 (the A1's 8007)")
    p.add_argument("--latency-ms", type=non_negative_float, default=0.0, help="one-way delay [ms]")
    p.add_argument("--jitter-ms", type=non_negative_float, default=0.0, help="further uniform delay [ms]")
    p.add_argument("--loss", type=non_negative_float, default=0.0, help="probability a datagram is lost")
    p.add_argument("--seconds", type=positive_float, help="serve this long (default: until Ctrl-C)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a DeployConfig setting")
    args = p.parse_args(argv)
    if not 0 < args.port < 65536:
        p.error(f"--port {args.port}: expected 1..65535")
    flags = [f"emulator.latency_ms={args.latency_ms}", f"emulator.jitter_ms={args.jitter_ms}"]
    config = build(
        DeployConfig, [], [*args.set, *flags, f"emulator.loss={args.loss}", "emulator.lockstep=false"]
    )
    raw_spec = read_policy_spec(policy_path(args.policy))[1]
    connection = connect_emulator(config, raw_spec)
    server = WireEmulator(connection.robot, port=args.port)
    print(f"emulated A1 on {LOOPBACK}:{args.port}", flush=True)
    try:
        server.run(args.seconds)
    finally:
        server.close()
        connection.close()
    print(
        f"served {server.commands} commands, {server.states} states; rejected {server.rejected}; "
        f"{'fell' if server.fell else 'no fall'}; walked {server.walked_m:.1f} m, "
        f"{server.displacement_m:.1f} m from where it stood",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    from legged_thermal.cli import run_main

    raise SystemExit(run_main(main))
