"""The controller's link to the A1 through the SDK's Python wrapper ``robot_interface`` (or the emulator's
stand-in, :mod:`legged_thermal.deploy.emulator`, which has the same names).

One low-level exchange per tick, as the SDK's examples do it (``example_position``): ``Recv`` and
``GetRecv`` the latest ``LowState``; fill ``LowCmd.motorCmd[0..11]`` (mode ``0x0A``, servo), ``SetSend``,
``Send``. None of the SDK's ``Safety`` calls is made: in v3.3.1 ``PowerProtect`` and ``PositionProtect``
end the process (``exit``) with the motors holding their last targets, and ``PositionLimit`` clamps
targets to the joint ranges exactly where the controller's own limit
(:func:`~legged_thermal.deploy.safety.limit_targets`) allows a margin that the policies use; the
controller's :class:`~legged_thermal.deploy.safety.SafetyMonitor` damps on power and joint range instead.

Before the SDK is touched: :func:`import_sdk` names a ``robot_interface`` of another SDK, and
:func:`check_route` answers a robot address this computer has no route to (v3.3.1's ``UDP`` constructor
would ``exit``).
"""

from __future__ import annotations

import errno
import socket
from types import ModuleType
from typing import Any

import numpy as np

from legged_thermal.deploy.observation import RobotState
from legged_thermal.deploy.safety import MotorCommand
from legged_thermal.errors import InputError

DEFAULT_ADDRESS = ("192.168.123.10", 8007, 8080)
"""v3.3's fixed robot address, port and local port (udp.h)."""
SERVO_MODE = 0x0A
"""A motor command's ``mode`` for the motor's own PD loop (the SDK's examples)."""
SDK_MISSING = (
    "the A1's Python wrapper robot_interface is not importable: build it from unitree_legged_sdk v3.3.1 "
    "(scripts/build_a1_sdk.sh SDK_DIR OUT_DIR, see docs/DEPLOY.md) and add OUT_DIR to PYTHONPATH, or run "
    "--robot sim"
)


SDK_NAMES = ("UDP", "LowCmd", "LowState", "LeggedType")
"""What the controller needs of unitree_legged_sdk's wrapper."""


class SdkMissingError(InputError):
    """``robot_interface`` cannot be imported, or it is another SDK's module of that name."""


class NoRouteError(InputError):
    """This computer has no route to the robot's address."""


def import_sdk() -> ModuleType:
    """The SDK's ``robot_interface`` module.

    Raises:
        SdkMissingError: It is not importable (the message says how to build it), or it is not
            unitree_legged_sdk's wrapper (motion_imitation's ``RobotInterface``, say).
    """
    try:
        import robot_interface  # the user's build of unitree_legged_sdk's python_wrapper
    except ImportError:
        raise SdkMissingError(SDK_MISSING) from None
    check_sdk(robot_interface)
    return robot_interface


def check_sdk(module: Any) -> None:
    """Refuse a ``robot_interface`` that lacks unitree_legged_sdk's low-level names (:data:`SDK_NAMES`).

    Raises:
        SdkMissingError: It lacks them; the message names the module's file and, for motion_imitation's
            wrapper (a ``RobotInterface`` class with ``send_command``), says so.
    """
    missing = [name for name in SDK_NAMES if not hasattr(module, name)]
    if not missing:
        return
    where = getattr(module, "__file__", None) or getattr(module, "__name__", "robot_interface")
    foreign = getattr(module, "RobotInterface", None)
    if foreign is not None and hasattr(foreign, "send_command"):
        kind = "motion_imitation's wrapper (RobotInterface.send_command)"
    else:
        kind = f"a module without {', '.join(missing)}"
    raise SdkMissingError(
        f"robot_interface at {where} is {kind}, not unitree_legged_sdk's low-level wrapper: put the folder "
        "of scripts/build_a1_sdk.sh's build first on PYTHONPATH (docs/DEPLOY.md)"
    )


def check_route(robot_ip: str, robot_port: int) -> None:
    """Ask the kernel for a route to ``robot_ip:robot_port`` (a UDP ``connect`` sends no packet).

    Raises:
        NoRouteError: No route (or no such address); the message says how to reach the A1.
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.connect((robot_ip, robot_port))
    except OSError as error:
        reason = errno.errorcode.get(error.errno or 0, type(error).__name__)
        raise NoRouteError(
            f"no route to the robot at {robot_ip}:{robot_port} ({reason}): connect this computer to the A1 "
            "by Ethernet with an address on 192.168.123.x, or set network.robot_ip (docs/DEPLOY.md)"
        ) from None
    finally:
        sock.close()


class RobotLink:
    """A ``robot_interface`` module's UDP link in low-level mode, in the controller's terms.

    Args:
        sdk: ``robot_interface`` or :mod:`legged_thermal.deploy.emulator`.
        robot_ip: The A1's low-level controller (192.168.123.10).
        robot_port: Its port (8007).
        local_port: This computer's port (8080).

    Raises:
        InputError: The module binds only v3.3's ``UDP(level)``, fixed to 192.168.123.10:8007, and
            another address was asked for.
    """

    def __init__(self, sdk: Any, *, robot_ip: str, robot_port: int = 8007, local_port: int = 8080) -> None:
        level = getattr(sdk, "LOWLEVEL", 0xFF)
        try:
            self.udp = sdk.UDP(level, local_port, robot_ip, robot_port)
        except TypeError:  # a v3.3 build that binds only the default address, UDP(level)
            if (robot_ip, robot_port, local_port) != DEFAULT_ADDRESS:
                raise InputError(
                    f"this robot_interface binds only UDP(level), fixed to 192.168.123.10:8007 from port "
                    f"8080: it cannot reach network.robot_ip {robot_ip}:{robot_port}; build it with "
                    "scripts/build_a1_sdk.sh (docs/DEPLOY.md)"
                ) from None
            self.udp = sdk.UDP(level)
        self.cmd, self.state = sdk.LowCmd(), sdk.LowState()
        self.udp.InitCmdData(self.cmd)
        self.cmd.levelFlag = level  # v3.3's UDP(port, ip, port, ...) leaves it to the caller
        self._last_tick: int | None = None

    def receive(self) -> RobotState | None:
        """The robot's state if a new one arrived since the last call, else None."""
        self.udp.Recv()
        self.udp.GetRecv(self.state)
        tick = int(self.state.tick)
        if tick == self._last_tick or (self._last_tick is None and tick == 0):
            return None
        self._last_tick = tick
        motors = self.state.motorState[:12]  # the wrapper's elements are views of the struct's
        imu = self.state.imu
        return RobotState(
            quaternion_wxyz=np.array(imu.quaternion, dtype=float),
            gyroscope=np.array(imu.gyroscope, dtype=float),
            joint_pos=np.array([m.q for m in motors]),
            joint_vel=np.array([m.dq for m in motors]),
            joint_torque=np.array([m.tauEst for m in motors]),
            motor_temperature=np.array([m.temperature for m in motors], dtype=float),
            tick=tick,
        )

    def send(self, command: MotorCommand) -> None:
        """Send ``command`` (robot order), as the controller limited it (no SDK ``Safety`` call)."""
        for k, motor in enumerate(self.cmd.motorCmd[:12]):
            motor.mode = SERVO_MODE
            motor.q = float(command.q[k])
            motor.dq = 0.0
            motor.Kp = float(command.kp[k])
            motor.Kd = float(command.kd[k])
            motor.tau = 0.0
        self.udp.SetSend(self.cmd)
        self.udp.Send()
