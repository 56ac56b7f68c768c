"""Fault drills through the wire-level emulated A1 on 127.0.0.1: an overload past the controller's power
limit, a stalled state stream, a joint past its range and Ctrl-C (SIGINT to the controller's process) each
end in damping within two control periods, with the MCAP log closed and readable.

The controller (``python -m legged_thermal.deploy --robot a1``) runs in its own process and exchanges the
A1's datagrams with a :class:`~legged_thermal.deploy.wire_emulator.WireEmulator` served here, in front of
the real-time emulated robot; the fault is put into the states it sends (or the signal into the
controller) after 25 policy periods. Each drill runs with two ``robot_interface`` modules in the
controller: ``codec``, whose ``UDP`` packs and unpacks with the project's codec
(:mod:`legged_thermal.deploy.wire`, always), and ``library``, unitree_legged_sdk v3.3.1's own (the module
of scripts/build_a1_sdk.sh on PYTHONPATH; skipped, with the reason, without it).

The latency is counted at the emulator in the controller's own ticks (500 Hz, 10 a control period): the
command datagrams that arrive from the fault (the first faulty state sent, the signal) to the first
damping one, so that a shared CPU slowing both processes does not count against the controller; the wall
time between the two is reported beside it. A stalled state is the controller's fault once the newest
state is ``safety.stale_periods`` old (the default 2 periods; the other drills run at 10): its latency is
counted from then, that is from the last state sent plus those periods. A drill whose state stalled before
its fault (a late state on a shared CPU: damping, but no drill) runs again. The figures, and the command
that made them:

    PYTHONPATH=OUT_DIR python tests/test_deploy_wire_faults.py docs/results/a1_sdk_wire_faults.json
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_deploy_wire_emulator import sdk_module

from legged_thermal.config import build
from legged_thermal.deploy import safety
from legged_thermal.deploy.config import DeployConfig
from legged_thermal.deploy.wire import WireCommand, WireState
from legged_thermal.resources import shipped_policy

LOOPBACK = "127.0.0.1"
SPEC = json.loads(shipped_policy("a1_thermal").with_name("policy.json").read_text())
DRILLS = {
    "overload": safety.POWER,
    "stalled state": safety.STALE_STATE,
    "joint past its range": safety.JOINT_RANGE,
    "ctrl-c": safety.INTERRUPT,
}
"""Each drill and the reason the controller must give."""
SDKS = ("codec", "library")
FAULT_AFTER_PERIODS = 25
"""Policy periods before the fault."""
TICKS_PER_PERIOD = 10
"""The controller's low-level ticks in a control period (500 Hz, 50 Hz)."""
QUIET_S = 0.5
"""No command for this long after the fault: the controller has stopped sending [s]."""
POS_STOP_F32 = float(np.float32(safety.POS_STOP))
"""The SDK's ``PosStopF`` as the datagram's float32 carries it."""
SETTINGS = ["safety.stand_s=1.0", "safety.hold_s=0.5", "safety.damping_s=0.2", "safety.connect_timeout_s=30"]
"""The controller's settings besides its address: a short stand-up, the robot made while it starts."""
STALE_PERIODS = {"stalled state": 2.0}
"""The drill's ``safety.stale_periods``: the default for the stall; 10 for the others (two Python processes
on a shared CPU), so that a late state does not end them before their fault."""
ATTEMPTS = 3
"""Runs of a drill whose state stalled before its fault (the shared CPU) before it counts as failed."""
CONTROLLER = (
    "import signal, sys, runpy\n"
    "signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C as in a terminal\n"
    "if {codec}:\n"
    "    sys.path.insert(0, {tests!r})\n"
    "    import test_deploy_wire_faults\n"
    "    sys.modules['robot_interface'] = test_deploy_wire_faults.codec_sdk()\n"
    "runpy.run_module('legged_thermal.deploy', run_name='__main__', alter_sys=True)\n"
)
"""``python -m legged_thermal.deploy`` with Ctrl-C raising KeyboardInterrupt, and the codec's module."""


# ------------------------------------------------------------------------------------------ the codec's SDK


class CodecUDP:
    """v3.3.1's ``UDP(level, localPort, targetIP, targetPort)`` over a socket on 127.0.0.1, packing the
    command and unpacking the state with the project's codec; ``Recv`` keeps the newest valid state."""

    def __init__(self, level: int, localPort: int, targetIP: str, targetPort: int) -> None:
        if targetIP != LOOPBACK:
            raise ValueError(f"the codec's UDP sends to {LOOPBACK} only, not {targetIP}")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOOPBACK, localPort))
        self.sock.setblocking(False)
        self.target = (targetIP, targetPort)
        self._datagram = b""
        self._state: WireState | None = None

    def InitCmdData(self, cmd: Any) -> None:
        """Nothing to set: the controller fills every field it sends."""

    def SetSend(self, cmd: Any) -> int:
        wire = WireCommand(level_flag=cmd.levelFlag)
        for k, motor in enumerate(cmd.motorCmd):
            wire.mode[k], wire.q[k], wire.dq[k] = motor.mode, motor.q, motor.dq
            wire.tau[k], wire.kp[k], wire.kd[k] = motor.tau, motor.Kp, motor.Kd
        self._datagram = wire.encode()
        return 0

    def Send(self) -> int:
        return self.sock.sendto(self._datagram, self.target)

    def Recv(self) -> int:
        while True:
            try:
                datagram = self.sock.recv(2048)
            except BlockingIOError:
                return 0
            try:
                self._state = WireState.decode(datagram)
            except ValueError:  # as the library, refuse a wrong length or CRC
                continue

    def GetRecv(self, state: Any) -> None:
        s = self._state
        if s is None:
            return
        state.levelFlag = s.level_flag
        state.imu.quaternion, state.imu.gyroscope = s.quaternion_wxyz.tolist(), s.gyroscope.tolist()
        for k, motor in enumerate(state.motorState[:12]):
            motor.q, motor.dq, motor.tauEst = float(s.q[k]), float(s.dq[k]), float(s.tau_est[k])
            motor.temperature = int(s.temperature[k])
        state.footForce, state.tick = s.foot_force.tolist(), s.tick


def codec_sdk() -> Any:
    """A ``robot_interface`` of the SDK's names: the emulator's structs, :class:`CodecUDP`."""
    import types

    from legged_thermal.deploy import emulator

    sdk = types.ModuleType("robot_interface")
    for name in ("LOWLEVEL", "LeggedType", "LowCmd", "LowState", "PosStopF", "Safety"):
        setattr(sdk, name, getattr(emulator, name))
    sdk.UDP = CodecUDP
    return sdk


# ------------------------------------------------------------------------------------------ the drills


class DrilledRobot:
    """The emulated robot as the server sees it: records every command as it arrives, and from
    :attr:`faulty` on sends states with the drill's fault (or none, stalled)."""

    def __init__(self, robot: Any, drill: str) -> None:
        self.robot, self.drill, self.lock = robot, drill, robot.lock
        self.arrivals: list[tuple[float, Any]] = []
        """(arrival time [s], command) of each command datagram."""
        self.policy_ticks = 0
        """Commands with the policy's gains."""
        self.faulty = False

    def send_command(self, command: Any) -> None:
        self.arrivals.append((time.monotonic(), command))
        self.policy_ticks += bool((command.kp == SPEC["kp"]).all())
        self.robot.send_command(command)

    def receive_state(self) -> Any:
        state = self.robot.receive_state()
        if state is None or not self.faulty or self.drill == "ctrl-c":
            return state
        if self.drill == "stalled state":
            return None
        if self.drill == "overload":  # 12 x 30 N m x 3 rad/s = 1080 W, past the 900 W limit
            return replace(state, tau=np.full(12, 30.0), dq=np.full(12, 3.0))
        q = state.q.copy()
        q[2] = safety.JOINT_RANGES[2, 1] + 0.5  # the FR calf 0.5 rad past its range (0.2 allowed)
        return replace(state, q=q)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((LOOPBACK, 0))
        return sock.getsockname()[1]


def is_damping(command: Any, damping_kd: float) -> bool:
    """No position loop (``PosStopF``), the damping gain, no torque."""
    return bool(
        (command.kp == 0.0).all()
        and (command.kd == damping_kd).all()
        and (command.q == POS_STOP_F32).all()
        and (command.tau == 0.0).all()
    )


class EarlyStall(Exception):
    """The state stalled (the shared CPU) before the drill's fault: the drill did not happen."""


def quiet(robot: DrilledRobot, fault_at: tuple[float, int] | None) -> bool:
    """The fault is past and no command has come for :data:`QUIET_S`: the controller is done sending."""
    return fault_at is not None and time.monotonic() - robot.arrivals[-1][0] > QUIET_S


def run_drill(drill: str, sdk: str, folder: Path) -> dict[str, Any]:
    """Run the controller against the drilled robot until it has stopped sending; the measured figures."""
    from legged_thermal.deploy.session import connect_emulator
    from legged_thermal.deploy.wire_emulator import POLL_S, WireEmulator
    from legged_thermal.telemetry import read_mcap

    config = build(DeployConfig, [], ["emulator.start_pose='standing'"])
    folder.mkdir(parents=True, exist_ok=True)
    mcap, log = folder / "drill.mcap", folder / "controller.log"
    port = free_port()
    net = [
        f"network.robot_ip='{LOOPBACK}'",
        f"network.robot_port={port}",
        f"network.local_port={free_port()}",
    ]
    program = CONTROLLER.format(codec=sdk == "codec", tests=str(Path(__file__).parent))
    argv = ["--policy", "a1_thermal", "--robot", "a1", "--command", "0.5", "0", "0", "--seconds", "10"]
    stale_periods = STALE_PERIODS.get(drill, 10.0)
    settings = [*net, *SETTINGS, f"safety.stale_periods={stale_periods}"]
    argv += ["--json", "--mcap", str(mcap), *[f"--set={s}" for s in settings]]
    fault_at = last_state = None  # (time [s], commands arrived by then)
    with open(log, "w") as out:  # it starts while the robot is made
        controller = subprocess.Popen([sys.executable, "-c", program, *argv], stdout=out, stderr=out)
    connection = server = None
    try:
        connection = connect_emulator(config, SPEC)  # real time
        robot = DrilledRobot(connection.robot, drill)
        server = WireEmulator(robot, port=port)
        deadline = time.monotonic() + 120.0
        while controller.poll() is None and time.monotonic() < deadline and not quiet(robot, fault_at):
            sent = server.states
            server.step()
            now = (time.monotonic(), len(robot.arrivals))
            if robot.faulty and fault_at is None and server.states > sent:
                fault_at = now  # the first faulty state is out
            if server.states > sent:
                last_state = now
            if not robot.faulty and robot.policy_ticks >= FAULT_AFTER_PERIODS * TICKS_PER_PERIOD:
                robot.faulty = True
                if drill == "ctrl-c":
                    os.kill(controller.pid, signal.SIGINT)
                    fault_at = (time.monotonic(), len(robot.arrivals))
                elif drill == "stalled state":
                    fault_at = last_state
            time.sleep(POLL_S)
        end = time.monotonic() + 0.1
        while time.monotonic() < end:  # the last datagrams in the socket's buffer
            server.step()
            time.sleep(POLL_S)
    finally:
        if server is not None:
            server.close()
        if connection is not None:
            connection.close()
        try:
            controller.wait(timeout=60.0)  # its interpreter's exit (torch's) takes a few seconds
        finally:
            if controller.poll() is None:
                controller.kill()
                controller.wait()
    output = log.read_text()
    assert controller.returncode == 0, output
    # the library prints its own lines ("UDP Initialized.") on stdout
    report = json.loads([line for line in output.splitlines() if line.startswith("{")][-1])
    if fault_at is None and report["reason"] == safety.STALE_STATE:
        raise EarlyStall(output)
    assert fault_at is not None, output
    damping_kd = config.safety.damping_kd
    arrivals, (fault_t, fault_index) = robot.arrivals, fault_at
    first = next(i for i in range(fault_index, len(arrivals)) if is_damping(arrivals[i][1], damping_kd))
    assert not any(is_damping(c, damping_kd) for _, c in arrivals[fault_index:first])
    assert all(is_damping(c, damping_kd) for _, c in arrivals[first:]), "a position command after damping"
    events = read_mcap(mcap, topics=["/deploy/event"])["/deploy/event"]  # raises unless closed
    stale_s = 0.0
    if drill == "stalled state":  # the fault: the newest state is stale_periods old
        stale_s = stale_periods * SPEC["control_period_s"]
        fault_index += round(stale_periods * TICKS_PER_PERIOD)
    return {
        "reason": report["reason"],
        "events": [message["phase"] for _, message in events],
        "last_event": events[-1][1],
        "policy_periods": report["policy_periods"],
        "latency_ticks": first - fault_index,
        "latency_periods": (first - fault_index) / TICKS_PER_PERIOD,
        "latency_wall_ms": round((arrivals[first][0] - fault_t - stale_s) * 1e3, 1),
        "damping_datagrams": len(arrivals) - first,
    }


def drill_figures(drill: str, sdk: str, folder: Path) -> dict[str, Any]:
    """:func:`run_drill`, again (up to :data:`ATTEMPTS` runs) where the state stalled before the fault."""
    for attempt in range(ATTEMPTS - 1):
        with contextlib.suppress(EarlyStall):
            return {**run_drill(drill, sdk, folder / str(attempt)), "early_stalls": attempt}
    return {**run_drill(drill, sdk, folder / str(ATTEMPTS - 1)), "early_stalls": ATTEMPTS - 1}


@pytest.mark.parametrize("sdk", SDKS)
@pytest.mark.parametrize("drill", DRILLS)
def test_fault_ends_in_damping_within_two_periods_with_the_log_closed(
    drill: str, sdk: str, tmp_path: Path
) -> None:
    if sdk == "library":
        sdk_module()
    figures = drill_figures(drill, sdk, tmp_path)
    reason = DRILLS[drill]
    assert figures["reason"] == reason, figures
    assert figures["events"] == ["connect", "stand", "policy", "damping"], figures
    assert figures["last_event"] == {"phase": "damping", "reason": reason}
    assert figures["policy_periods"] >= FAULT_AFTER_PERIODS, figures
    assert figures["latency_periods"] <= 2.0, figures
    assert figures["latency_wall_ms"] <= 10 * 20.0, figures  # a gross bound in wall time: a shared CPU
    assert figures["damping_datagrams"] >= 50, figures  # damping_s = 0.2 s at 500 Hz: 100 sent


def main(out: Path, repeats: int = 3) -> None:
    """Every drill ``repeats`` times with each module that is importable; the figures as JSON in ``out``."""
    import platform
    import tempfile

    from legged_thermal.provenance import git_commit, run_info

    try:
        import robot_interface
    except ImportError:
        sdks, library = ["codec"], None
    else:
        sdks, library = list(SDKS), f"{robot_interface.__file__} ({robot_interface.SDK_VERSION})"
    runs: dict[str, dict[str, list[dict[str, Any]]]] = {sdk: {} for sdk in sdks}
    for sdk in sdks:
        for drill in DRILLS:
            for _ in range(repeats):
                with tempfile.TemporaryDirectory() as folder:
                    figures = drill_figures(drill, sdk, Path(folder))
                runs[sdk].setdefault(drill, []).append(figures)
                print(sdk, drill, figures, flush=True)
    worst = {
        sdk: {drill: max(f["latency_periods"] for f in runs[sdk][drill]) for drill in DRILLS} for sdk in sdks
    }
    system = platform.freedesktop_os_release().get("PRETTY_NAME", platform.system())
    commit = subprocess.run(
        ["git", "-C", str(Path(__file__).resolve().parent.parent), "rev-parse", "HEAD"],
        capture_output=True,
        text=True,
    ).stdout.strip()
    result = {
        "what": "fault drills of python -m legged_thermal.deploy --robot a1 against the wire-level emulated "
        "A1 on 127.0.0.1 (tests/test_deploy_wire_faults.py): latency from the fault (the first faulty state "
        "sent; a stall: the last state sent plus safety.stale_periods; Ctrl-C: the SIGINT) to the first "
        "damping datagram at the emulator, in the controller's ticks / 10 (control periods) and in wall time",
        "command": f"PYTHONPATH=OUT_DIR python tests/test_deploy_wire_faults.py {out}",
        "commit": commit,
        "uncommitted_changes": git_commit().endswith("-dirty"),
        "date": run_info("cpu")["date"],
        "machine": f"{platform.machine()} {system}, Python {platform.python_version()}, "
        f"{os.cpu_count()} CPU cores shared, load average {os.getloadavg()[0]:.1f} at the end",
        "modules": {"codec": "CodecUDP of the test over legged_thermal/deploy/wire.py", "library": library},
        "worst_latency_periods": worst,
        "runs": runs,
    }
    out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit("usage: python tests/test_deploy_wire_faults.py OUT.json")
    main(Path(sys.argv[1]))
