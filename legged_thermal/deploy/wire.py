"""The A1's low-level UDP datagrams as unitree_legged_sdk v3.3.1 packs them: a 610-byte command from the
controller, a 771-byte state from the robot, each ending in the SDK's CRC32.

The headers (``comm.h``) give the structs the controller fills; the library packs them into these
datagrams itself, with the torque, the gains and the estimated torque as int16. The layout here was taken
from datagrams that the library sent and accepted on 127.0.0.1
(``tests/fixtures/a1_sdk_v3.3.1_datagrams.json``, made by ``scripts/capture_a1_datagrams.py``):

- command: a 10-byte header (``levelFlag`` u8, ``commVersion`` u16, ``robotID`` u16, ``SN`` u32,
  ``bandWidth`` u8); 20 motors of 27 bytes (``mode`` u8, ``q`` f32, ``dq`` f32, ``tau`` x 256, ``Kp`` x 32,
  ``Kd`` x 16 as int16, 12 reserved bytes); 4 LEDs (r, g, b); 40 bytes of ``wirelessRemote``; ``reserve``
  u32; ``crc`` u32;
- state: the same header; the IMU (``quaternion`` w, x, y, z, ``gyroscope``, ``accelerometer``, ``rpy``,
  f32 each, ``temperature`` i8); 20 motors of 32 bytes (``mode`` u8, ``q`` f32, ``dq`` f32, ``ddq`` int16,
  ``tauEst`` x 256 as int16, ``q_raw`` f32, ``dq_raw`` f32, ``ddq_raw`` int16, ``temperature`` i8, 8
  reserved bytes); ``footForce`` and ``footForceEst`` (4 int16 each: raw counts); ``tick`` u32 [us];
  40 bytes of ``wirelessRemote``; ``reserve`` u32; ``crc`` u32.

The CRC is the SDK's: CRC-32 with polynomial 0x04C11DB7, initial value 0xFFFFFFFF, MSB first over the
little-endian 32-bit words of the datagram but its last (incomplete) word, and stored in its last 4 bytes.
Little-endian throughout (x86-64 and arm64). Light to import: numpy and struct only.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

COMMAND_LENGTH = 610
STATE_LENGTH = 771
HEADER = struct.Struct("<BHHIB")
COMMAND_MOTOR = struct.Struct("<Bffhhh12x")
STATE_MOTOR = struct.Struct("<Bffhhffhb8x")
IMU = struct.Struct("<4f3f3f3fb")
MOTORS = 20
TAU_SCALE, KP_SCALE, KD_SCALE = 256.0, 32.0, 16.0
"""The int16 scales of the command's torque, Kp and Kd and of the state's ``tauEst``."""
POLYNOMIAL = 0x04C11DB7
COMMAND_TAIL = 10 + MOTORS * COMMAND_MOTOR.size + 12 + 40
"""Offset of the command's ``reserve``."""
STATE_FEET = 10 + IMU.size + MOTORS * STATE_MOTOR.size
"""Offset of the state's ``footForce``."""


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        value = byte << 24
        for _ in range(8):
            value = ((value << 1) ^ POLYNOMIAL if value & 0x80000000 else value << 1) & 0xFFFFFFFF
        table.append(value)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc32(data: bytes) -> int:
    """The SDK's CRC of ``data`` (its whole 32-bit words; see the module docstring).

    Each word's bits enter most significant first, which is a byte-wise MSB-first CRC over the words'
    bytes in big-endian order: a table of 256 entries does 8 bits at a time.
    """
    value = 0xFFFFFFFF
    words = len(data) // 4
    for byte in struct.pack(f">{words}I", *struct.unpack(f"<{words}I", data[: 4 * words])):
        value = ((value << 8) & 0xFFFFFFFF) ^ _CRC_TABLE[(value >> 24) ^ byte]
    return value


def _seal(body: bytearray) -> bytes:
    """``body`` with the CRC of its words but the last in its last 4 bytes."""
    words = len(body) // 4 - 1
    struct.pack_into("<I", body, len(body) - 4, crc32(bytes(body[: 4 * words])))
    return bytes(body)


def crc_ok(datagram: bytes) -> bool:
    words = len(datagram) // 4 - 1
    return struct.unpack_from("<I", datagram, len(datagram) - 4)[0] == crc32(datagram[: 4 * words])


def _int16(value: float, scale: float) -> int:
    """``value x scale`` cut to an int16 as the library does: toward zero, wrapping past +-32768."""
    raw = int(value * scale) & 0xFFFF
    return raw - 0x10000 if raw >= 0x8000 else raw


@dataclass
class WireCommand:
    """The motors' part of a command datagram, 20 motors (0..11 are FR_0..RL_2)."""

    level_flag: int = 0xFF
    mode: np.ndarray = field(default_factory=lambda: np.zeros(MOTORS, dtype=int))
    q: np.ndarray = field(default_factory=lambda: np.zeros(MOTORS))
    """[rad]"""
    dq: np.ndarray = field(default_factory=lambda: np.zeros(MOTORS))
    """[rad/s]"""
    tau: np.ndarray = field(default_factory=lambda: np.zeros(MOTORS))
    """[N m], as the wire carries it (a multiple of 1/256)."""
    kp: np.ndarray = field(default_factory=lambda: np.zeros(MOTORS))
    """[N m/rad], a multiple of 1/32."""
    kd: np.ndarray = field(default_factory=lambda: np.zeros(MOTORS))
    """[N m s/rad], a multiple of 1/16."""

    def encode(self) -> bytes:
        body = bytearray(COMMAND_LENGTH)
        HEADER.pack_into(body, 0, self.level_flag, 0, 0, 0, 0)
        for k in range(MOTORS):
            COMMAND_MOTOR.pack_into(
                body,
                10 + k * COMMAND_MOTOR.size,
                int(self.mode[k]),
                float(self.q[k]),
                float(self.dq[k]),
                _int16(self.tau[k], TAU_SCALE),
                _int16(self.kp[k], KP_SCALE),
                _int16(self.kd[k], KD_SCALE),
            )
        return _seal(body)

    @classmethod
    def decode(cls, datagram: bytes) -> WireCommand:
        """Raises ValueError: not a command datagram (its length or CRC)."""
        if len(datagram) != COMMAND_LENGTH or not crc_ok(datagram):
            raise ValueError(f"not a v3.3.1 command datagram ({len(datagram)} bytes, CRC {crc_ok(datagram)})")
        command = cls(level_flag=datagram[0])
        for k in range(MOTORS):
            mode, q, dq, tau, kp, kd = COMMAND_MOTOR.unpack_from(datagram, 10 + k * COMMAND_MOTOR.size)
            command.mode[k], command.q[k], command.dq[k] = mode, q, dq
            command.tau[k], command.kp[k], command.kd[k] = tau / TAU_SCALE, kp / KP_SCALE, kd / KD_SCALE
        return command


@dataclass
class WireState:
    """The parts of a state datagram that the controller reads (12 motors, robot order)."""

    quaternion_wxyz: np.ndarray
    gyroscope: np.ndarray
    """[rad/s]"""
    q: np.ndarray
    dq: np.ndarray
    tau_est: np.ndarray
    """[N m], a multiple of 1/256."""
    temperature: np.ndarray
    """(12,) int [C]"""
    foot_force: np.ndarray
    """(4,) int16 raw counts."""
    tick: int
    """[us]"""
    level_flag: int = 0xFF

    def encode(self) -> bytes:
        body = bytearray(STATE_LENGTH)
        HEADER.pack_into(body, 0, self.level_flag, 0, 0, 0, 0)
        IMU.pack_into(body, 10, *map(float, self.quaternion_wxyz), *map(float, self.gyroscope), *[0.0] * 6, 0)
        for k in range(12):
            STATE_MOTOR.pack_into(
                body,
                10 + IMU.size + k * STATE_MOTOR.size,
                0x0A,
                float(self.q[k]),
                float(self.dq[k]),
                0,
                _int16(self.tau_est[k], TAU_SCALE),
                float(self.q[k]),
                float(self.dq[k]),
                0,
                max(-128, min(127, int(self.temperature[k]))),
            )
        struct.pack_into("<4h", body, STATE_FEET, *(max(-32768, min(32767, int(v))) for v in self.foot_force))
        struct.pack_into("<I", body, STATE_FEET + 16, int(self.tick) & 0xFFFFFFFF)
        return _seal(body)

    @classmethod
    def decode(cls, datagram: bytes) -> WireState:
        """Raises ValueError: not a state datagram (its length or CRC)."""
        if len(datagram) != STATE_LENGTH or not crc_ok(datagram):
            raise ValueError(f"not a v3.3.1 state datagram ({len(datagram)} bytes, CRC {crc_ok(datagram)})")
        imu = IMU.unpack_from(datagram, 10)
        motors = [STATE_MOTOR.unpack_from(datagram, 10 + IMU.size + k * STATE_MOTOR.size) for k in range(12)]
        return cls(
            quaternion_wxyz=np.array(imu[0:4]),
            gyroscope=np.array(imu[4:7]),
            q=np.array([m[1] for m in motors]),
            dq=np.array([m[2] for m in motors]),
            tau_est=np.array([m[4] / TAU_SCALE for m in motors]),
            temperature=np.array([m[8] for m in motors]),
            foot_force=np.array(struct.unpack_from("<4h", datagram, STATE_FEET)),
            tick=struct.unpack_from("<I", datagram, STATE_FEET + 16)[0],
            level_flag=datagram[0],
        )
