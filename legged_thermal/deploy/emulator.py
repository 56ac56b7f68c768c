"""A stand-in for the A1's ``robot_interface`` module (the pybind11 wrapper of unitree_legged_sdk), backed
by an :class:`~legged_thermal.deploy.emulated_robot.EmulatedA1`.

It has the names a low-level controller uses, as the SDK's headers and its Python wrapper define them
(unitree_legged_sdk v3.3: ``include/unitree_legged_sdk/comm.h``, ``udp.h``, ``safety.h``, ``quadruped.h``,
``a1_const.h``; the wrapper's ``python_wrapper/python_interface.cpp``; ``examples/example_position.cpp``):
``LOWLEVEL``, ``LeggedType.A1``, ``UDP(level, localPort, targetIP, targetPort)`` with ``InitCmdData``,
``SetSend``, ``Send``, ``Recv``, ``GetRecv``; ``LowCmd.motorCmd[20]`` (``mode``, ``q``, ``dq``, ``tau``,
``Kp``, ``Kd``), ``LowState.imu`` (``quaternion`` w, x, y, z, ``gyroscope``, ``accelerometer``, ``rpy``),
``LowState.motorState[20]`` (``q``, ``dq``, ``tauEst``, ``temperature``), ``footForce``, ``tick``;
``Safety(LeggedType.A1)`` with ``PositionLimit`` and ``PowerProtect``. Motors 0..11 are FR_0..RL_2.

``UDP`` reaches the emulated robot served at its target address (:func:`serve`); with none there, it sends
into the void and never receives, as with a robot that is off. In lock-step, each ``Send`` moves the
robot's simulated time on by one low-level tick. ``Safety`` is a stand-in: the SDK's is in its binary
library, so ``PowerProtect`` here only puts the command into damping mode while the motors' estimated
power (``sum |tau dq|``) exceeds ``factor x 10 %`` of :data:`POWER_LIMIT_W`; ``PositionLimit`` clamps
position targets to ``a1_const.h``'s ranges.
"""

from __future__ import annotations

import enum
from typing import Any

import numpy as np

from legged_thermal.deploy.emulated_robot import POS_STOP, VEL_STOP, Command, EmulatedA1

HIGHLEVEL = 0x00
LOWLEVEL = 0xFF
PosStopF = POS_STOP
VelStopF = VEL_STOP
ROBOT_IP = "192.168.123.10"
"""The A1's low-level controller (``UDP_SERVER_IP_BASIC`` of udp.h)."""
ROBOT_PORT = 8007
LOCAL_PORT = 8080
POWER_LIMIT_W = 1000.0
"""The stand-in ``PowerProtect``'s power at factor 10 [W]."""
A1_RANGES = [(-0.802, 0.802), (-1.05, 4.19), (-2.7, -0.916)]
"""``a1_const.h``: hip, thigh, calf position limits [rad]."""


class LeggedType(enum.Enum):
    Aliengo = 0
    A1 = 1


class IMU:
    def __init__(self) -> None:
        self.quaternion = [1.0, 0.0, 0.0, 0.0]
        self.gyroscope = [0.0, 0.0, 0.0]
        self.accelerometer = [0.0, 0.0, 0.0]
        self.rpy = [0.0, 0.0, 0.0]
        self.temperature = 0


class MotorState:
    def __init__(self) -> None:
        self.mode = 0
        self.q = self.dq = self.ddq = self.tauEst = 0.0
        self.q_raw = self.dq_raw = self.ddq_raw = 0.0
        self.temperature = 0
        self.reserve = [0, 0]


class MotorCmd:
    def __init__(self) -> None:
        self.mode = 0
        self.q = self.dq = self.tau = self.Kp = self.Kd = 0.0
        self.reserve = [0, 0, 0]


class LED:
    def __init__(self) -> None:
        self.r = self.g = self.b = 0


class LowState:
    def __init__(self) -> None:
        self.levelFlag = self.commVersion = self.robotID = self.SN = self.bandWidth = 0
        self.imu = IMU()
        self.motorState = [MotorState() for _ in range(20)]
        self.footForce = [0, 0, 0, 0]
        self.footForceEst = [0, 0, 0, 0]
        self.tick = 0
        self.wirelessRemote = [0] * 40
        self.reserve = self.crc = 0


class LowCmd:
    def __init__(self) -> None:
        self.levelFlag = self.commVersion = self.robotID = self.SN = self.bandWidth = 0
        self.motorCmd = [MotorCmd() for _ in range(20)]
        self.led = [LED() for _ in range(4)]
        self.wirelessRemote = [0] * 40
        self.reserve = self.crc = 0


_SERVED: dict[tuple[str, int], tuple[EmulatedA1, float | None]] = {}


def serve(
    robot: EmulatedA1, *, lockstep_tick_s: float | None, ip: str = ROBOT_IP, port: int = ROBOT_PORT
) -> None:
    """Put ``robot`` at ``ip:port`` for the ``UDP`` objects made from now on.

    Args:
        robot: The emulated robot.
        lockstep_tick_s: Lock-step: each ``Send`` moves simulated time on by this [s]; None: real time
            (the robot's own thread, :meth:`EmulatedA1.start`, keeps the time).
        ip: Address the controller's ``UDP`` targets.
        port: Port the controller's ``UDP`` targets.
    """
    _SERVED[(ip, port)] = (robot, lockstep_tick_s)


def unserve(ip: str = ROBOT_IP, port: int = ROBOT_PORT) -> None:
    """No robot at ``ip:port`` any more."""
    _SERVED.pop((ip, port), None)


class UDP:
    """The low-level link to the robot at ``targetIP:targetPort`` (udp.h)."""

    def __init__(
        self, level: int, localPort: int = LOCAL_PORT, targetIP: str = ROBOT_IP, targetPort: int = ROBOT_PORT
    ) -> None:
        self.level = level
        self.robot, self.tick_s = _SERVED.get((targetIP, targetPort), (None, None))
        self._send: Command | None = None
        self._recv: Any = None

    def InitCmdData(self, cmd: LowCmd) -> None:
        cmd.levelFlag = self.level

    def SetSend(self, cmd: LowCmd) -> int:
        motors = cmd.motorCmd[:12]
        self._send = Command(
            q=np.array([m.q for m in motors], dtype=float),
            dq=np.array([m.dq for m in motors], dtype=float),
            kp=np.array([m.Kp for m in motors], dtype=float),
            kd=np.array([m.Kd for m in motors], dtype=float),
            tau=np.array([m.tau for m in motors], dtype=float),
        )
        return 0

    def Send(self) -> int:
        robot = self.robot
        if robot is None or self._send is None:
            return 0
        with robot.lock:
            robot.send_command(self._send)
            if self.tick_s is not None:
                robot.advance(self.tick_s)
        return 1

    def Recv(self) -> int:
        if self.robot is None:
            return 0
        with self.robot.lock:
            state = self.robot.receive_state()
        if state is not None:
            self._recv = state
        return int(state is not None)

    def GetRecv(self, state: LowState) -> None:
        s = self._recv
        if s is None:
            return
        state.levelFlag = self.level
        state.imu.quaternion = s.quaternion_wxyz.tolist()
        state.imu.gyroscope = s.gyroscope.tolist()
        for k, motor in enumerate(state.motorState[:12]):
            motor.q, motor.dq, motor.tauEst = float(s.q[k]), float(s.dq[k]), float(s.tau[k])
            motor.temperature = int(s.temperature[k])
        state.footForce = s.foot_force.tolist()
        state.tick = s.tick


class Safety:
    """safety.h's checks, stand-ins (see the module docstring)."""

    def __init__(self, legged_type: LeggedType) -> None:
        self.legged_type = legged_type
        self.power_trips = 0
        """Calls of :meth:`PowerProtect` that damped the command."""

    def PositionLimit(self, cmd: LowCmd) -> None:
        for k, motor in enumerate(cmd.motorCmd[:12]):
            if motor.q < POS_STOP:
                low, high = A1_RANGES[k % 3]
                motor.q = min(max(motor.q, low), high)

    def PowerProtect(self, cmd: LowCmd, state: LowState, factor: int) -> None:
        power = 0.0
        for motor, measured in zip(cmd.motorCmd[:12], state.motorState[:12], strict=True):
            kp = motor.Kp if motor.q < POS_STOP else 0.0
            tau = kp * (motor.q - measured.q if kp else 0.0) + motor.Kd * (-measured.dq) + motor.tau
            power += abs(tau * measured.dq)
        if power > POWER_LIMIT_W * factor / 10.0:
            self.power_trips += 1
            for motor in cmd.motorCmd[:12]:
                motor.q, motor.Kp, motor.tau = POS_STOP, 0.0, 0.0
