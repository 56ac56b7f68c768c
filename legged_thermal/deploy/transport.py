"""The controller's link to the A1 through the SDK's Python wrapper ``robot_interface`` (or the emulator's
stand-in, :mod:`legged_thermal.deploy.emulator`, which has the same names).

One low-level exchange per tick, as the SDK's examples do it (``example_position``): ``Recv`` and
``GetRecv`` the latest ``LowState``; fill ``LowCmd.motorCmd[0..11]`` (mode ``0x0A``, servo), apply the
SDK's ``Safety.PowerProtect``, ``SetSend``, ``Send``. The SDK's ``Safety.PositionLimit`` is not applied:
it clamps targets to the joint ranges exactly, and the controller's own limit
(:func:`~legged_thermal.deploy.safety.limit_targets`) allows a margin past them that the policies use.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np

from legged_thermal.deploy.observation import RobotState
from legged_thermal.deploy.safety import MotorCommand
from legged_thermal.errors import InputError

SERVO_MODE = 0x0A
"""A motor command's ``mode`` for the motor's own PD loop (the SDK's examples)."""
SDK_MISSING = (
    "the A1's Python wrapper robot_interface is not importable: build it from unitree_legged_sdk "
    "(cmake -DPYTHON_BUILD=TRUE .., see docs/DEPLOY.md) and add the folder of robot_interface*.so to "
    "PYTHONPATH, or run --robot sim"
)


class SdkMissingError(InputError):
    """``robot_interface`` cannot be imported."""


def import_sdk() -> ModuleType:
    """The SDK's ``robot_interface`` module.

    Raises:
        SdkMissingError: It is not importable (the message says how to build it).
    """
    try:
        import robot_interface  # the user's build of unitree_legged_sdk's python_wrapper
    except ImportError:
        raise SdkMissingError(SDK_MISSING) from None
    return robot_interface


class RobotLink:
    """A ``robot_interface`` module's UDP link in low-level mode, in the controller's terms.

    Args:
        sdk: ``robot_interface`` or :mod:`legged_thermal.deploy.emulator`.
        robot_ip: The A1's low-level controller (192.168.123.10).
        robot_port: Its port (8007).
        local_port: This computer's port (8080).
        power_level: ``PowerProtect``'s factor, 1-10.
    """

    def __init__(
        self, sdk: Any, *, robot_ip: str, robot_port: int = 8007, local_port: int = 8080, power_level: int = 9
    ) -> None:
        level = getattr(sdk, "LOWLEVEL", 0xFF)
        try:
            self.udp = sdk.UDP(level, local_port, robot_ip, robot_port)
        except TypeError:  # a v3.3 build that binds only the default address, UDP(level)
            self.udp = sdk.UDP(level)
        self.safety = sdk.Safety(sdk.LeggedType.A1)
        self.cmd, self.state = sdk.LowCmd(), sdk.LowState()
        self.udp.InitCmdData(self.cmd)
        self.power_level = power_level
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
        """Send ``command`` (robot order) through the SDK's position limit and power protection."""
        for k, motor in enumerate(self.cmd.motorCmd[:12]):
            motor.mode = SERVO_MODE
            motor.q = float(command.q[k])
            motor.dq = 0.0
            motor.Kp = float(command.kp[k])
            motor.Kd = float(command.kd[k])
            motor.tau = 0.0
        self.safety.PowerProtect(self.cmd, self.state, self.power_level)
        self.udp.SetSend(self.cmd)
        self.udp.Send()
