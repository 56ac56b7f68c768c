"""Capture golden low-level datagrams of unitree_legged_sdk v3.3.1 through its built Python module, on the
loopback interface only (127.0.0.1), for the codec's tests.

    PYTHONPATH=OUT_DIR python scripts/capture_a1_datagrams.py tests/fixtures/a1_sdk_v3.3.1_datagrams.json

OUT_DIR is scripts/build_a1_sdk.sh's. Two commands that the library packs and sends (a walking one with
the shipped policies' gains, and one with gains and a torque that wrap), caught by a socket at
127.0.0.1; one state that :class:`~legged_thermal.deploy.wire.WireState` encodes, sent to the library,
and what the library's ``GetRecv`` made of it. Written as JSON with the datagrams in hex.
"""

from __future__ import annotations

import json
import socket
import sys
import time
from pathlib import Path

import numpy as np

LOOPBACK = "127.0.0.1"
CONTROLLER_PORT, ROBOT_PORT = 18080, 18007
"""Ports of this capture (not the A1's 8080 and 8007, so that it never meets a robot's traffic)."""


def motor_values() -> dict[str, list[float]]:
    rng = np.random.default_rng(0)
    return {
        "q": [round(float(v), 4) for v in np.tile([0.0, 0.8, -1.5], 4) + rng.uniform(-0.2, 0.2, 12)],
        "dq": [0.0] * 12,
        "tau": [0.0] * 12,
        "kp": [20.0] * 12,
        "kd": [0.5] * 12,
    }


def capture_command(sdk, udp, catcher: socket.socket, values: dict[str, list[float]]) -> str:
    cmd = sdk.LowCmd()
    cmd.levelFlag = sdk.LOWLEVEL
    for k, motor in enumerate(cmd.motorCmd[:12]):
        motor.mode = 0x0A
        motor.q, motor.dq, motor.tau = values["q"][k], values["dq"][k], values["tau"][k]
        motor.Kp, motor.Kd = values["kp"][k], values["kd"][k]
    udp.SetSend(cmd)
    udp.Send()
    return catcher.recvfrom(4096)[0].hex()


def main(out: Path) -> None:
    import robot_interface as sdk

    from legged_thermal.deploy.wire import WireState

    assert sdk.SDK_VERSION == "v3.3.1", sdk.SDK_VERSION
    catcher = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    catcher.bind((LOOPBACK, ROBOT_PORT))
    catcher.settimeout(2.0)
    udp = sdk.UDP(sdk.LOWLEVEL, CONTROLLER_PORT, LOOPBACK, ROBOT_PORT)
    walking = motor_values()
    wrapping = {**walking, "kp": [2000.0] * 12, "kd": [3000.0] * 12, "tau": [500.0] * 12}
    commands = [
        {"name": name, "motors": values, "datagram": capture_command(sdk, udp, catcher, values)}
        for name, values in (("walking", walking), ("wrapping", wrapping))
    ]
    state = WireState(
        quaternion_wxyz=np.array([0.9987, 0.0200, -0.0400, 0.0150]),
        gyroscope=np.array([0.10, -0.25, 0.05]),
        q=np.array(walking["q"]),
        dq=np.linspace(-3.0, 3.0, 12),
        tau_est=np.linspace(-12.0, 12.0, 12),
        temperature=np.arange(35, 47),
        foot_force=np.array([120, -3, 455, 0]),
        tick=123456789,
    )
    datagram = state.encode()
    catcher.sendto(datagram, (LOOPBACK, CONTROLLER_PORT))
    time.sleep(0.05)
    udp.Recv()
    low = sdk.LowState()
    udp.GetRecv(low)
    motors = low.motorState[:12]
    decoded = {
        "levelFlag": low.levelFlag,
        "quaternion": list(low.imu.quaternion),
        "gyroscope": list(low.imu.gyroscope),
        "q": [m.q for m in motors],
        "dq": [m.dq for m in motors],
        "tauEst": [m.tauEst for m in motors],
        "temperature": [m.temperature for m in motors],
        "footForce": list(low.footForce),
        "tick": low.tick,
    }
    fixture = {
        "sdk": "unitree_legged_sdk v3.3.1 (commit 20929b54030c), lib/libunitree_legged_sdk_amd64.so",
        "capture": "PYTHONPATH=OUT_DIR python scripts/capture_a1_datagrams.py " + str(out),
        "commands": commands,
        "state": {"datagram": datagram.hex(), "library_decoded": decoded},
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(fixture, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: python scripts/capture_a1_datagrams.py OUT.json", file=sys.stderr)
        raise SystemExit(2)
    main(Path(sys.argv[1]))
